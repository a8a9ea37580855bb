"""The backends behind the step (spectralcells/backend.py): the numba one gives the
NumPy reference's numbers, operation by operation."""
import numpy as np
import pytest

from conftest import assert_close

pytest.importorskip("numba")

from spectralcells.backend import NumbaBackend, NumpyBackend  # noqa: E402


@pytest.fixture
def spectra(grid, rng):
    shape = (4,) + grid.fshape

    def draw():
        return grid.drop_nyquist(rng.standard_normal(shape) + 1j * rng.standard_normal(shape))
    return draw


def test_grid_owns_one_backend_per_name(grid):
    assert grid.backend("numpy") is grid.backend("numpy")
    assert isinstance(grid.backend("numba"), NumbaBackend)
    assert type(grid.backend("numpy")) is NumpyBackend and grid.backend("numpy").kernels is None
    assert grid.backend("numba").kernels is not None


@pytest.mark.parametrize("moved", [True, False])
def test_combine_and_translate_agree(grid, spectra, rng, moved):
    """``sum_t c_t E_t a_t`` with terms in and out of the new frame, a term without a
    rate (an implicit part), the rank-one sum, and the in-place form."""
    dx, dy = rng.uniform(-3, 3, 4), rng.uniform(-3, 3, 4)
    u0, N0, u1, N1, Lu = (spectra() for _ in range(5))
    want = None
    for name in ("numpy", "numba"):
        be = grid.backend(name)
        shift = be.shift(dx, dy) if moved else None
        terms = [(u0.copy(), 2.0, N0, 0.5, False), (u1, -0.5, N1, -0.25, True),
                 (Lu, 0.3, None, 0.0, True)]
        rhs, total = be.combine(terms, shift, want_total=True)
        if total is not None:
            assert_close(total, rhs.sum(axis=0))
        if want is None:
            want = rhs
            E = grid.shift_factors(dx, dy) if moved else 1.0
            assert_close(rhs, 2.0 * u0 + 0.5 * N0 + E * (-0.5 * u1 - 0.25 * N1 + 0.3 * Lu))
        else:
            assert_close(rhs, want)
        first = terms[0][0]
        again, _ = be.combine(terms, shift, out=first if name == "numba" else None)
        assert_close(again, want)


@pytest.mark.parametrize("implicit_part", [True, False])
def test_combine_carries_the_kept_level(grid, spectra, rng, implicit_part):
    """A kept level's term writes the level in the new frame (``E u``, ``E N``) and
    adds ``E (c u + cN N)``, alone, paired with the next term, or before an implicit
    part and a moved level (the terms of SBDF1's start, SBDF2 and CNAB2)."""
    dx, dy = rng.uniform(-3, 3, 4), rng.uniform(-3, 3, 4)
    u0, N0, u1, N1, Lu = (spectra() for _ in range(5))
    E = grid.shift_factors(dx, dy)
    for rest in ([], [(u1, -0.5, N1, -0.25, True)]):
        extra = [(Lu, 0.3, None, 0.0, True)] if implicit_part else []
        want = E * (2.0 * u0 + 0.5 * N0)
        want = want + sum(c * E * a + (cN * E * N if N is not None else 0)
                          for a, c, N, cN, _ in extra + rest)
        for name in ("numpy", "numba"):
            be = grid.backend(name)
            into = (np.empty_like(u0), np.empty_like(N0))
            terms = [(u0, 2.0, N0, 0.5, True, into)] + extra + rest
            rhs, total = be.combine(terms, be.shift(dx, dy), want_total=True)
            assert_close(into[0], E * u0)
            assert_close(into[1], E * N0)
            assert_close(rhs, want)
            if total is not None:
                assert_close(total, rhs.sum(axis=0))


@pytest.mark.parametrize("form", ["in place", "two terms", "carry and pair",
                                  "carry, implicit part"])
def test_combine_solves_in_its_last_pass(grid, spectra, rng, form):
    """``combine(..., diagonal=d)`` is ``solve(combine(...), d)`` on both backends, in
    every kind of last pass (one-term in place, one-term, a carry with its pair, an
    implicit part after a carry), and leaves the earlier passes unsolved."""
    dx, dy = rng.uniform(-3, 3, 4), rng.uniform(-3, 3, 4)
    u0, N0, u1, N1, Lu = (spectra() for _ in range(5))
    d = 1.5 + 0.8 * grid.k2
    for name in ("numpy", "numba"):
        be = grid.backend(name)
        shift = be.shift(dx, dy)

        def terms():
            into = (np.empty_like(u0), np.empty_like(N0))
            return {"in place": [(u0.copy(), 2.0, N0, 0.5, True)],
                    "two terms": [(u0, 2.0, N0, 0.5, False), (u1, -0.5, N1, -0.25, True)],
                    "carry and pair": [(u0, 2.0, N0, 0.5, True, into),
                                       (u1, -0.5, N1, -0.25, True)],
                    "carry, implicit part": [(u0, 2.0, N0, 0.5, True, into),
                                             (Lu, 0.3, None, 0.0, True)]}[form]
        t = terms()
        out = t[0][0] if form == "in place" and name == "numba" else None
        plain, _ = be.combine(t, shift, out=out)
        want = grid.backend("numpy").solve(plain.copy(), d)
        t = terms()
        out = t[0][0] if form == "in place" and name == "numba" else None
        got, _ = be.combine(t, shift, out=out, diagonal=d)
        assert_close(got, want)
        assert np.abs(got - plain).max() > 0.1 * np.abs(plain).max()   # it did solve
        if len(t[0]) > 5:   # the carried level is written unsolved
            assert_close(t[0][5][0], grid.shift_factors(dx, dy) * u0)


@pytest.mark.parametrize("rank_one", [True, False])
def test_solve_agrees(grid, spectra, rank_one):
    rhs = spectra()
    d = 1.5 + grid.k2
    e = 0.1 * grid.k2 if rank_one else None
    ref = grid.backend("numpy").solve(rhs, d, e)
    got = grid.backend("numba").solve(rhs.copy(), d, e)
    assert_close(got, ref)
    if rank_one:   # (d + e 1 1^T) x = rhs away from the zeroed Nyquist modes
        back = d * ref + e * ref.sum(axis=0)
        assert_close(back, grid.drop_nyquist(rhs.copy()))
