"""Array module, FFT plans, fused kernels and the step's array operations behind one
interface, owned by the grid (:meth:`spectralcells.grid.Grid.backend`).

A backend has the array module ``xp``; ``plan(batch, inverse)``, the batched real
transforms of a layer's hot loop (pyFFTW objects that own their arrays); ``kernels``,
the fused kernels of the explicit pass (the module :mod:`spectralcells.kernels` on the
numba backend, ``None`` on the NumPy reference, whose layer evaluates the NumPy
expressions of :mod:`spectralcells.physics`).

The integrator (:mod:`spectralcells.timestepping`) writes one IMEX step; what it needs
of the arrays is three operations on half spectra ``(cell, ny, nkx)``:

- ``shift(dx, dy)``: the exact translation of field ``i`` by ``(dx_i, dy_i)``, in the
  form :meth:`combine` takes;
- ``combine(terms, shift)``: the right-hand side ``sum_t c_t E_t a_t`` of a step, each
  term a level's spectrum, explicit rate or implicit part with its coefficient, carried
  to the new level's frame (``E_t`` the shift) on the way when it is not there yet, and
  the levels the history keeps written out in the new frame in the same pass;
- ``solve(rhs, d, e, total)``: ``(d + e 1 1^T) x = rhs`` per wavenumber (the implicit
  operator, diagonal plus the rank-one adhesion coupling across cells), the Nyquist
  modes zeroed. Without the coupling (``e`` none: per-cell windows, or no adhesion
  term) the solve is a product per wavenumber, and ``combine(..., diagonal=d)`` does
  it in the rhs's own last pass.

:class:`NumpyBackend` is the reference: plain array expressions, new arrays.
:class:`NumbaBackend` does the same in the fused kernels of :mod:`spectralcells.kernels`:
the translation's factors built on the fly from their two separable axes, the rhs and
its sum over cells in one pass, the solve in place (and, for one-step schemes, the rhs
in place of the old level). Both give the same numbers to round-off
(``tests/test_kernels.py``). A GPU backend (CuPy, cuFFT) would implement the same
methods on its arrays; nothing above this module asks which backend it runs on.
"""
from __future__ import annotations

import numpy as np

from . import kernels as _kernels

_ONE2 = np.ones((1, 1), complex)   # placeholder factors of terms already in the new frame


class NumpyBackend:
    """The reference implementation (NumPy expressions) for the arrays of ``grid``."""

    name = "numpy"
    xp = np
    kernels = None

    def __init__(self, grid):
        self.grid = grid

    def plan(self, batch: int, inverse: bool, real=None):
        """A private batched transform of ``batch`` fields that owns its arrays
        (:meth:`spectralcells.grid.Grid.new_plan`)."""
        return self.grid.new_plan(batch, inverse=inverse, real=real)

    def shift(self, dx, dy):
        """The translation by ``(dx_i, dy_i)``: the multipliers ``exp(-i k . d_i)``
        ``(cell, ny, nkx)``."""
        return self.grid.shift_factors(dx, dy)

    def combine(self, terms, shift, out=None, want_total=False, diagonal=None):
        """``(rhs, total)``: ``rhs = sum_t c_t E_t a_t`` over ``terms``, tuples ``(a, c,
        N, cN, move)`` that stand for ``c a + cN N`` (``N`` may be ``None``), shifted by
        ``shift`` when ``move`` (and ``shift`` is not ``None``), or ``(a, c, N, cN,
        True, (a_out, N_out))``: a level the history keeps, whose ``E a`` and ``E N``
        are written to ``a_out, N_out`` too (the carry into the new level's frame). The
        rates are summed first, then the levels, in the order given. ``diagonal``:
        ``d`` of an implicit operator without the rank-one coupling; ``rhs`` then comes
        back solved, ``solve(rhs, d)``. ``out`` and ``want_total`` are hints this
        backend does not need (``total`` is ``None``)."""
        def moved(a, move):
            return a * shift if move and shift is not None else a

        terms = [_carried(t, shift) for t in terms]
        rhs = None
        for a, c, N, cN, move in terms:
            if N is not None and cN:
                x = cN * moved(N, move)
                if rhs is None:
                    rhs = x
                else:
                    rhs += x
        for a, c, N, cN, move in terms:
            if c:
                x = c * moved(a, move)
                if rhs is None:
                    rhs = x
                else:
                    rhs += x
        if diagonal is not None:
            rhs = self.solve(rhs, diagonal)
        return rhs, None

    def solve(self, rhs, d, e=None, total=None):
        """``x`` with ``(d + e 1 1^T) x = rhs`` per wavenumber (Sherman-Morrison across
        cells; ``e`` ``None``: ``x = rhs/d``), the Nyquist modes zeroed. ``total``:
        ``sum_i rhs_i`` when the caller has it."""
        if e is None:
            x = rhs / d
        else:
            t = (rhs.sum(axis=0) if total is None else total) / (d + rhs.shape[0] * e)
            x = (rhs - e * t) / d
        return self.grid.drop_nyquist(x)


class NumbaBackend(NumpyBackend):
    """:class:`NumpyBackend` on the fused kernels (module doc)."""

    name = "numba"

    def __init__(self, grid):
        if not _kernels.AVAILABLE:
            raise ValueError("the numba backend needs numba: pip install spectralcells[fast]")
        super().__init__(grid)
        # the kernels for the grid's threads (serial at one thread)
        self.kernels = _kernels.Kernels(grid.threads)
        # the wavenumbers as integer multiples m k1 of the lowest (the Nyquist mode's 0)
        self._kx1, self._mx = _multiples(grid.kx[0], grid.nx * grid.h)
        self._ky1, self._my = _multiples(grid.ky[:, 0], grid.ny * grid.h)

    def shift(self, dx, dy):
        """The translation's separable factors ``(exp(-i kx dx_i), exp(-i ky dy_i))``
        (:meth:`spectralcells.grid.Grid.shift_axes`, in a kernel: powers of one factor
        per cell and axis, :func:`spectralcells.kernels.phase_powers`)."""
        g = self.grid
        dx = np.ascontiguousarray(dx, dtype=np.float64)
        dy = np.ascontiguousarray(dy, dtype=np.float64)
        if g.cdtype != np.complex128:    # the factors in single precision: as the grid
            return g.shift_axes(dx, dy)
        ex = np.empty((dx.shape[0], g.kx.shape[1]), g.cdtype)
        ey = np.empty((dy.shape[0], g.ky.shape[0]), g.cdtype)
        self.kernels.phase_powers(dx, self._kx1, self._mx, ex)
        self.kernels.phase_powers(dy, self._ky1, self._my, ey)
        return ex, ey

    def combine(self, terms, shift, out=None, want_total=False, diagonal=None):
        """One pass per term, ``rhs (=|+=) E (c a + cN N)``, except that a kept level is
        carried into the new frame in the pass of the term after it
        (:func:`kernels.carry_axpy`: a second-order step's carry and rhs in one pass);
        ``out``: the first term's ``a`` to overwrite with the rhs (one-step schemes,
        whose old level nothing keeps); ``want_total``: ``sum_i rhs_i`` too,
        accumulated in the last pass; ``diagonal``: the solve by ``d`` in the last pass
        too, each row while it is in cache (it had been a pass of its own over the
        spectra, as long as a one-term pass)."""
        first = terms[0][0]
        rhs = out if out is not None else np.empty_like(first)
        total = np.empty(rhs.shape[1:], rhs.dtype)
        ex, ey = shift if shift is not None else (_ONE2, _ONE2)
        inv_d = self._inverse(diagonal) if diagonal is not None else None
        rt = self.grid.dtype.type    # single-precision coefficients keep the pass single

        def term(t):
            a, c, N, cN, move = t[:5]
            if N is None:
                N, cN = a, 0.0
            return a, rt(c), N, rt(cN), move and shift is not None, \
                (t[5] if len(t) > 5 else None)

        terms = [term(t) for t in terms]
        j = 0
        while j < len(terms):
            a, c, N, cN, move, into = terms[j]
            if into is None:
                last = j + 1 == len(terms)
                args = (ex if move else _ONE2, ey if move else _ONE2, move, total,
                        want_total and last, inv_d if last else None)
                if rhs is a:
                    self.kernels.shift_axpy_inplace(rhs, c, N, cN, *args)
                else:
                    self.kernels.shift_axpy(rhs, j == 0, a, c, N, cN, *args)
                j += 1
                continue
            assert rhs is not a, "a level the history keeps cannot be overwritten"
            # the next term joins the carry's pass unless it carries a level of its own;
            # a carried level alone gets a zero second term
            pair = j + 1 < len(terms) and terms[j + 1][5] is None
            b, d, M, dM, move1, _ = terms[j + 1] if pair else (a, rt(0.0), N, rt(0.0),
                                                               False, None)
            last = j + 1 + pair == len(terms)
            self.kernels.carry_axpy(rhs, j == 0, a, c, N, cN, *into, b, d, M, dM, move1,
                                    ex, ey, total, want_total and last,
                                    inv_d if last else None)
            j += 1 + pair
        return rhs, total if want_total else None

    def _inverse(self, d):
        """``1/d`` with the Nyquist modes 0, in the grid's precision: the solve by a
        diagonal operator as the product the rhs's last pass applies."""
        inv = np.ascontiguousarray(1.0 / d, dtype=self.grid.dtype)
        return self.grid.drop_nyquist(inv)

    def solve(self, rhs, d, e=None, total=None):
        """:meth:`NumpyBackend.solve` in place on ``rhs``."""
        g = self.grid
        rank1 = e is not None
        if rank1:
            if total is None:
                total = rhs.sum(axis=0)
        else:
            e, total = d, rhs[0]   # placeholders, unused
        self.kernels.solve_rank1(rhs, d, e, total, rank1,
                             g.ny // 2 if g.ny % 2 == 0 else -1,
                             g.nx // 2 if g.nx % 2 == 0 else -1)
        return rhs


def _carried(term, shift):
    """A combine term with its kept level carried (``E a``, ``E N`` written to its
    targets, the term then in the new frame), as the plain five-tuple."""
    if len(term) < 6 or term[5] is None:
        return term[:5]
    a, c, N, cN, _, (a_out, N_out) = term
    a_out[...] = a * shift
    N_out[...] = N * shift
    return a_out, c, N_out, cN, False


def _multiples(k, L):
    """``(k1, m)``: the wavenumbers ``k`` of a periodic axis of length ``L`` as ``m k1``,
    ``k1 = 2 pi / L``, ``m`` integers (checked)."""
    k1 = 2.0 * np.pi / float(L)
    tol = 8 * np.finfo(np.asarray(k).dtype).eps    # single-precision grids store k so
    m = np.rint(np.asarray(k, dtype=np.float64) / k1).astype(np.int64)
    if not np.allclose(m * k1, k, rtol=tol, atol=tol * k1):
        raise ValueError("the wavenumbers are not integer multiples of 2 pi / L")
    return k1, m


BACKENDS = {"numpy": NumpyBackend, "numba": NumbaBackend}
