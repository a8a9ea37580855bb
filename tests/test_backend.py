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
        if moved:
            assert_close(be.translate(u1, shift), grid.shift_factors(dx, dy) * u1)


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
