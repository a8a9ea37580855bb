"""Fused real- and Fourier-space kernels behind the time step.

Each kernel does in one pass over memory what the NumPy references of
:mod:`spectralcells.terms` and :mod:`spectralcells.physics` write as several
expressions (which allocate a temporary per operator); ``tests/test_kernels.py`` checks
every kernel against them to round-off. The kernels restate no term of the model: the
explicit passes evaluate the pointwise form of :mod:`spectralcells.terms` with the
coefficients the terms declare, and one kernel per pass serves the whole box and the
per-cell windows (the box being windows at origin 0). The loops run cell by cell: one
cell's field (``ny x nx`` values, about 90 kB on the paper's grid) stays in cache while
it is read several times.

The kernels are compiled by numba (``cache=True``, so a process pays the compile cost
only the first time a signature is seen on a machine). Without numba, ``AVAILABLE`` is
false and :class:`spectralcells.model.CellLayer` uses the NumPy expressions instead.

Shapes: ``phih`` ``(cell, ny, nkx)`` complex, ``phi`` ``(cell, ny, nx)`` real, per-cell
``(cell,)``, scalar fields ``(ny, nx)`` or ``(ny, nkx)``.
"""
from __future__ import annotations

import math
import types

import numpy as np

try:
    import numba

    AVAILABLE = True
except ImportError:  # numba is the optional ``fast`` extra
    numba = None
    AVAILABLE = False


def _jit(fn, parallel=False, reassoc=True):
    if numba is None:
        return fn
    # Only reassociation (vectorised sums) and fused multiply-adds: results stay
    # deterministic for a given machine and agree with NumPy to round-off; no
    # finite-math assumptions, so a diverging run still shows its NaNs.
    return numba.njit(cache=True, nogil=True, boundscheck=False, parallel=parallel,
                      fastmath={"reassoc", "contract"} if reassoc else {"contract"})(fn)


def _pjit(fn, reassoc=True):
    """A kernel compiled for several threads: its ``prange`` loops run in parallel.
    ``reassoc=False`` for the passes partitioned by rows: they must add the cells in
    the serial kernel's order, which reassociation may change."""
    return _jit(fn, parallel=True, reassoc=reassoc)


def _rows(fn):
    return _pjit(fn, reassoc=False)


def _both(fn):
    """``(serial, parallel)`` compilations of one kernel whose outer loop is a
    ``prange`` over cells (rows): serially it is a plain ``range``. The parallel one
    must only be called with the kernel's sums over cells switched off (they would
    race); :class:`Kernels` then adds them in a pass partitioned by rows."""
    # numba's cache names a compilation by the function's qualified name and keys it
    # by signature, not by its flags: the parallel one gets a name of its own, or the
    # two would load each other's machine code
    par = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel",
                             fn.__defaults__, fn.__closure__)
    par.__qualname__ = fn.__qualname__ + "_parallel"
    par.__doc__ = fn.__doc__
    return _jit(fn), _pjit(par)


prange = numba.prange if numba is not None else range

# where a cell's pointwise velocity counts for the step's displacement: on its support, not
# in the tails, where grad phi_i (and so what the velocity advects) vanishes
SUPPORT = 0.05


# ----------------------------------------------------------------------------------------
# Fourier space, before the inverse transforms

def prepare_spectra(a, scale, k2, wxx, wxy, w, phi_in, lap_in, want_lap,
                    Dxx, Dxy, area, sxx, sxy, c_stress, want_stress):
    """One pass over the spectra that fills the inverse transforms' inputs and the
    per-cell integrals that Parseval gives for free.

    Complex arrays come as real views (``(..., 2 nkx)``: re, im interleaved) and the
    per-wavenumber tables are repeated for both halves (:func:`interleave`), so every
    loop is a plain vectorisable real loop. ``phi_in = scale phih`` and
    (``want_lap``) ``lap_in = -scale k^2 phih`` (here ``k2`` is already
    ``-scale k^2``): the ``1/(nx ny)`` of the inverse transform is applied here, not as
    a pass over the real output. By Parseval (``w`` the half-spectrum weights times
    ``dA/(nx ny)``): ``area_i = int phi_i^2``, ``Dxx_i = -1/2 int (phi_x^2 - phi_y^2)``,
    ``Dxy_i = -int phi_x phi_y`` (eq. 7; ``wxx = w (kx^2 - ky^2)``, ``wxy = w kx ky``).
    With ``want_stress``: ``sxx = c_stress sum_i Dxx_i phih_i``, likewise ``sxy``, the
    spectra of the active stress ``sigma_D = c_stress sum_i phi_i D_i`` (eq. 8,
    ``c_stress = -zeta``: :class:`spectralcells.terms.ActiveStress`), summed
    while cell ``i``'s spectrum is still in cache.
    """
    n, ny, nk = a.shape
    if want_stress:
        sxx[:, :] = 0.0
        sxy[:, :] = 0.0
    for i in prange(n):
        axx = 0.0
        axy = 0.0
        a2 = 0.0
        for j in range(ny):
            if want_lap:
                for k in range(nk):
                    p = a[i, j, k]
                    phi_in[i, j, k] = p * scale
                    lap_in[i, j, k] = p * k2[j, k]
                    p2 = p * p
                    a2 += w[j, k] * p2
                    axx += wxx[j, k] * p2
                    axy += wxy[j, k] * p2
            else:
                for k in range(nk):
                    p = a[i, j, k]
                    phi_in[i, j, k] = p * scale
                    p2 = p * p
                    a2 += w[j, k] * p2
                    axx += wxx[j, k] * p2
                    axy += wxy[j, k] * p2
        area[i] = a2
        Dxx[i] = -0.5 * axx
        Dxy[i] = -axy
        if want_stress:
            cxx = c_stress * Dxx[i]
            cxy = c_stress * Dxy[i]
            for j in range(ny):
                for k in range(nk):
                    p = a[i, j, k]
                    sxx[j, k] += cxx * p
                    sxy[j, k] += cxy * p


prepare_spectra, _prepare_spectra_parallel = _both(prepare_spectra)


@_rows
def _stress_rows(a, Dxx, Dxy, c_stress, sxx, sxy):
    """The active-stress sums of :func:`prepare_spectra` partitioned by rows (each
    thread owns rows of ``sxx, sxy``; per element the cells are added in index order,
    as in the serial kernel)."""
    n, ny, nk = a.shape
    for j in prange(ny):
        for k in range(nk):
            sxx[j, k] = 0.0
            sxy[j, k] = 0.0
        for i in range(n):
            cxx = c_stress * Dxx[i]
            cxy = c_stress * Dxy[i]
            for k in range(nk):
                p = a[i, j, k]
                sxx[j, k] += cxx * p
                sxy[j, k] += cxy * p


def gradient_inputs(a, kxs, kys, gx_in, gy_in):
    """The inverse transforms' inputs of ``grad phi_i`` in one pass over the spectra:
    ``gx_in = i kxs phih``, ``gy_in = i kys phih`` (``kxs`` ``(nkx,)``, ``kys`` ``(ny,)``:
    the first-derivative wavenumbers times ``1/(nx ny)``); complex arrays as interleaved
    real views, ``i c (p + i q) = -c q + i c p`` (NumPy's product with ``0 + i c``)."""
    n, ny, nk2 = a.shape
    for i in prange(n):
        for j in range(ny):
            cy = kys[j]
            for m in range(nk2 // 2):
                p = a[i, j, 2 * m]
                q = a[i, j, 2 * m + 1]
                cx = kxs[m]
                gx_in[i, j, 2 * m] = -(q * cx)
                gx_in[i, j, 2 * m + 1] = p * cx
                gy_in[i, j, 2 * m] = -(q * cy)
                gy_in[i, j, 2 * m + 1] = p * cy


gradient_inputs, _gradient_inputs_parallel = _both(gradient_inputs)


def interleave(table):
    """A real per-wavenumber table ``(ny, nkx)`` repeated for the real and imaginary
    parts of a complex array viewed as real, ``(ny, 2 nkx)``."""
    return np.ascontiguousarray(np.repeat(table, 2, axis=-1))



# ----------------------------------------------------------------------------------------
# Fourier space, after the forward transform and in the time step

def advect_explicit(Nh, phih, ikx, iky, vx, vy):
    """``Nh_i -= (i kx vx_i + i ky vy_i) phih_i`` in place (explicit ``V_i . grad phi_i``)."""
    n, ny, nk = phih.shape
    for i in prange(n):
        for j in range(ny):
            for k in range(nk):
                Nh[i, j, k] -= (ikx[k] * vx[i] + iky[j] * vy[i]) * phih[i, j, k]


advect_explicit, _advect_explicit_parallel = _both(advect_explicit)


@_jit
def _solve_row(x, i, j, inv_d):
    """Row ``j`` of cell ``i`` times the inverse of a diagonal implicit operator (its
    Nyquist modes 0, :meth:`spectralcells.backend.NumbaBackend._inverse`), while the row
    is still in cache: the solve of a step without the rank-one coupling, in the rhs's
    last pass instead of a pass of its own over all spectra (:func:`solve_rank1`)."""
    for k in range(x.shape[2]):
        x[i, j, k] = x[i, j, k] * inv_d[j, k]


def shift_axpy(out, first, u, cu, N, cN, ex, ey, shift, total, want_total, inv_d,
               solve):
    """``out (=|+=) E (cu u + cN N)``, ``E_i = ey_i[:, None] ex_i[None, :]`` the exact
    translation ``exp(-i k . d_i)`` of :meth:`Grid.shift_factors`, built on the fly
    (``shift`` false: ``E = 1``). With ``want_total``, ``total = sum_i out_i`` (the
    rank-one solve's sum) on return. With ``solve`` (the last term of a step whose
    implicit operator is diagonal), ``out`` then times ``inv_d`` ``(ny, nk)``: the
    solve in the same pass (:func:`_solve_row`)."""
    n, ny, nk = u.shape
    if want_total:
        total[:, :] = 0.0
    for i in prange(n):
        for j in range(ny):
            if shift:
                eyj = ey[i, j]
                for k in range(nk):
                    v = (cu * u[i, j, k] + cN * N[i, j, k]) * (eyj * ex[i, k])
                    out[i, j, k] = v if first else out[i, j, k] + v
            else:
                for k in range(nk):
                    v = cu * u[i, j, k] + cN * N[i, j, k]
                    out[i, j, k] = v if first else out[i, j, k] + v
            if solve:
                _solve_row(out, i, j, inv_d)
            if want_total:
                for k in range(nk):
                    total[j, k] += out[i, j, k]


shift_axpy, _shift_axpy_parallel = _both(shift_axpy)


def carry_axpy(out, first, u0, cu0, N0, cN0, u0_out, N0_out, u1, cu1, N1, cN1, move1,
               ex, ey, total, want_total, inv_d, solve):
    """A kept level carried into the new frame and the next term, in one pass:
    ``u0_out = E u0``, ``N0_out = E N0`` and ``out (=|+=) cu0 u0_out + cN0 N0_out + E1
    (cu1 u1 + cN1 N1)``, ``E1 = E`` where ``move1``, else 1 (``E`` as in
    :func:`shift_axpy`). A second-order step's carry of level n and its rhs with level
    n-1 read each input once and write three arrays, where the carry and two one-term
    passes read seven and wrote five. (Two terms without a carry do not gain from one
    pass: each one-term pass is bound by what it writes, and the pair ran 2-4 % slower,
    ``validation/ab_step.py``.) ``solve``: as in :func:`shift_axpy`."""
    n, ny, nk = u0.shape
    if want_total:
        total[:, :] = 0.0
    for i in prange(n):
        for j in range(ny):
            eyj = ey[i, j]
            # one inner loop per case, without branches: a branch there keeps it scalar
            if move1:
                for k in range(nk):
                    e = eyj * ex[i, k]
                    a = u0[i, j, k] * e
                    b = N0[i, j, k] * e
                    u0_out[i, j, k] = a
                    N0_out[i, j, k] = b
                    v = cu0 * a + cN0 * b
                    v = v if first else out[i, j, k] + v
                    out[i, j, k] = v + (cu1 * u1[i, j, k] + cN1 * N1[i, j, k]) * e
            else:
                for k in range(nk):
                    e = eyj * ex[i, k]
                    a = u0[i, j, k] * e
                    b = N0[i, j, k] * e
                    u0_out[i, j, k] = a
                    N0_out[i, j, k] = b
                    v = cu0 * a + cN0 * b
                    v = v if first else out[i, j, k] + v
                    out[i, j, k] = v + (cu1 * u1[i, j, k] + cN1 * N1[i, j, k])
            if solve:
                _solve_row(out, i, j, inv_d)
            if want_total:
                for k in range(nk):
                    total[j, k] += out[i, j, k]


carry_axpy, _carry_axpy_parallel = _both(carry_axpy)


def shift_axpy_inplace(u, cu, N, cN, ex, ey, shift, total, want_total, inv_d, solve):
    """:func:`shift_axpy` with ``out = u``, ``first`` true (one-step schemes): ``u <- E
    (cu u + cN N)`` in place, one complex value at a time (then solved, with
    ``solve``)."""
    n, ny, nk = u.shape
    if want_total:
        total[:, :] = 0.0
    for i in prange(n):
        for j in range(ny):
            if shift:
                eyj = ey[i, j]
                for k in range(nk):
                    u[i, j, k] = (cu * u[i, j, k] + cN * N[i, j, k]) * (eyj * ex[i, k])
            else:
                for k in range(nk):
                    u[i, j, k] = cu * u[i, j, k] + cN * N[i, j, k]
            if solve:
                _solve_row(u, i, j, inv_d)
            if want_total:
                for k in range(nk):
                    total[j, k] += u[i, j, k]


shift_axpy_inplace, _shift_axpy_inplace_parallel = _both(shift_axpy_inplace)


@_rows
def _sum_rows(u, total):
    """``total = sum_i u_i`` partitioned by rows, the cells added in index order (the
    sum of :func:`shift_axpy` on several threads)."""
    n, ny, nk = u.shape
    for j in prange(ny):
        for k in range(nk):
            total[j, k] = 0.0
        for i in range(n):
            for k in range(nk):
                total[j, k] += u[i, j, k]


def phase_powers(d, k1, m, out):
    """``out[i, j] = exp(-i k[j] d[i])``, the factors of
    :meth:`spectralcells.grid.Grid.shift_axes`, for wavenumbers that are integer
    multiples of one, ``k[j] = m[j] k1`` (a grid's: ``m`` from ``-ny/2`` to ``nkx - 1``,
    0 for a zeroed Nyquist mode): per cell one cosine and sine, ``e = exp(-i k1 d_i)``,
    then ``out[i, j] = e^m[j]`` by repeated products (the conjugate for ``m < 0``), one
    sine and cosine per cell instead of one per factor, agreeing with the complex
    exponential to about ``|m|`` rounding errors."""
    top = 0
    for j in range(m.shape[0]):
        top = max(top, abs(m[j]))
    for i in range(d.shape[0]):
        a = d[i] * k1
        e = complex(math.cos(a), -math.sin(a))
        pw = np.empty(top + 1, dtype=out.dtype)
        pw[0] = 1.0
        for q in range(1, top + 1):
            pw[q] = pw[q - 1] * e
        for j in range(m.shape[0]):
            mj = m[j]
            out[i, j] = pw[mj] if mj >= 0 else pw[-mj].conjugate()


phase_powers = _jit(phase_powers)   # serial at every thread count (Kernels.phase_powers)


def solve_rank1(x, d, e, total, rank1, nyq_row, nyq_col):
    """In place ``x <- (x - e total/(d + n e))/d``: ``(d + e 1 1^T) x = rhs`` per
    wavenumber by Sherman-Morrison (``rank1`` false: ``x/d``), then the Nyquist row
    ``nyq_row`` and column ``nyq_col`` zeroed (``-1``: none)."""
    n, ny, nk = x.shape
    inv_d = np.empty((ny, nk), dtype=d.dtype)
    t = np.zeros((ny, nk), dtype=x.dtype)
    for j in range(ny):
        for k in range(nk):
            inv_d[j, k] = 1.0 / d[j, k]
            if rank1:
                t[j, k] = e[j, k] * (total[j, k] / (d[j, k] + n * e[j, k]))
    if nyq_row >= 0:
        inv_d[nyq_row, :] = 0.0
    if nyq_col >= 0:
        inv_d[:, nyq_col] = 0.0
    for i in prange(n):
        for j in range(ny):
            for k in range(nk):
                x[i, j, k] = (x[i, j, k] - t[j, k]) * inv_d[j, k]


solve_rank1, _solve_rank1_parallel = _both(solve_rank1)


# ----------------------------------------------------------------------------------------
# the implicit rigid-body velocity coupling (:mod:`spectralcells.coupling`)

@_jit
def _cover_row(phi, i, j, gj, o, NX, thr, cnt, occ):
    """Adds row ``j`` of cell ``i``'s field (box row ``gj``, first box column ``o``; the
    whole box: ``gj = j``, ``o = 0``) to the cover of :func:`cover_points`; returns the
    entries it had to ignore."""
    maxk = occ.shape[2]
    dropped = 0
    for k in range(phi.shape[2]):
        if phi[i, j, k] > thr:
            gk = _wrap(o, k, NX)
            m = cnt[gj, gk]
            if m < maxk:
                occ[gj, gk, m] = i
                cnt[gj, gk] = m + 1
            else:
                dropped += 1
    return dropped


@_jit
def cover_points(phi, thr, cnt, occ):
    """Which cells cover each point: ``cnt[y, x]`` cells with ``phi > thr`` there, listed
    in ``occ[y, x, :cnt]`` (at most ``occ.shape[2]``; further ones are ignored). Returns
    the number of ignored entries. (Fused into :func:`local_rate` on the fast path.)"""
    n, ny, nx = phi.shape
    cnt[:, :] = 0
    dropped = 0
    for i in range(n):
        for j in range(ny):
            dropped += _cover_row(phi, i, j, j, 0, nx, thr, cnt, occ)
    return dropped


@_jit
def _point_fields(phi, occ, j, k, m, oy, ox, sx, sy, f, gx, gy):
    """``phi`` and its central-difference gradient (``sx, sy``: half the inverse
    spacings) at box point ``(j, k)`` in each of the ``m`` cells ``occ[j, k, :m]``
    covering it, into ``f, gx, gy[:m]``."""
    n, wy, wx = phi.shape
    ny, nx = occ.shape[0], occ.shape[1]
    for q in range(m):
        i = occ[j, k, q]
        # the point in cell i's own field, and its neighbours there
        lj = j - oy[i]
        lj = lj + ny if lj < 0 else lj
        lk = k - ox[i]
        lk = lk + nx if lk < 0 else lk
        jp = lj + 1 if lj + 1 < wy else 0
        jm = lj - 1 if lj > 0 else wy - 1
        kp = lk + 1 if lk + 1 < wx else 0
        km = lk - 1 if lk > 0 else wx - 1
        f[q] = phi[i, lj, lk]
        gx[q] = (phi[i, lj, kp] - phi[i, lj, km]) * sx
        gy[q] = (phi[i, jp, lk] - phi[i, jm, lk]) * sy


@_jit
def _add_pair_terms(T, p, c, f, gx, gy, q, r):
    """Adds the point's term of the pair of cells ``q, r`` (of :func:`_point_fields`) to
    ``T[p]``: ``c phi_q phi_r (phi_q + phi_r)`` times the symmetrised ``grad phi_q (x)
    grad phi_r``."""
    w = c * f[q] * f[r] * (f[q] + f[r])
    T[p, 0] += w * gx[q] * gx[r]
    T[p, 1] += 0.5 * w * (gx[q] * gy[r] + gy[q] * gx[r])
    T[p, 2] += w * gy[q] * gy[r]


@_jit
def _new_pair(slot, pa, pb, T, lo, hi, p):
    """Enter the pair ``lo < hi`` as pair ``p`` of :func:`pair_stiffness`'s list, its
    terms zero."""
    slot[lo, hi] = p
    pa[p] = lo
    pb[p] = hi
    T[p, 0] = 0.0
    T[p, 1] = 0.0
    T[p, 2] = 0.0


@_jit
def pair_stiffness(phi, cnt, occ, c, hx, hy, slot, pa, pb, T, oy, ox):
    """For every pair ``a < b`` of cells covering a common point (``cnt, occ`` of
    :func:`cover_points`): ``T[p] = c sum phi_a phi_b (phi_a + phi_b) grad phi_a (x)
    grad phi_b``, symmetric part as ``(xx, xy, yy)``, ``p`` the pair's index, ``pa[p],
    pb[p]`` its cells; the integral weight ``dA`` is in ``c``. Gradients by central
    differences (spacings ``hx, hy``; the result is only a stabiliser, see
    :mod:`spectralcells.coupling`). ``slot`` is ``(cell, cell)`` of ``-1`` on entry and
    on return. ``oy, ox``: where each cell's field starts on the grid of ``cnt`` (zeros
    for fields on the whole grid; :mod:`spectralcells.windows`). Returns the number of
    pairs, or ``-1`` when more than ``len(pa)``."""
    ny, nx = cnt.shape
    cap = pa.shape[0]
    maxk = occ.shape[2]
    npair = 0
    overflow = False
    gx = np.empty(maxk, dtype=np.float64)
    gy = np.empty(maxk, dtype=np.float64)
    f = np.empty(maxk, dtype=np.float64)
    sx = 0.5 / hx
    sy = 0.5 / hy
    for j in range(ny):
        for k in range(nx):
            m = cnt[j, k]
            if m < 2:
                continue
            _point_fields(phi, occ, j, k, m, oy, ox, sx, sy, f, gx, gy)
            for q in range(m):
                a = occ[j, k, q]
                for r in range(q + 1, m):
                    b = occ[j, k, r]
                    lo, hi = (a, b) if a < b else (b, a)
                    p = slot[lo, hi]
                    if p < 0:
                        if npair == cap:
                            overflow = True
                            continue
                        p = npair
                        _new_pair(slot, pa, pb, T, lo, hi, p)
                        npair += 1
                    _add_pair_terms(T, p, c, f, gx, gy, q, r)
    for p in range(npair):
        slot[pa[p], pb[p]] = -1
    return -1 if overflow else npair


# a cell's partners within one band of rows in _pair_stiffness_bands: a confluent cell
# has about six, a squeezed one a few more; a band that needs more falls back to the
# serial kernel
BAND_PARTNERS = 24


@_pjit
def _pair_stiffness_bands(phi, cnt, occ, c, hx, hy, oy, ox, nb, la, lb, lT, lcount,
                          partner, pslot, npart):
    """The point terms of :func:`pair_stiffness` summed per band of box rows (``nb``
    bands, one per thread): band ``b``'s pairs, in the order the serial pass meets them
    there, are ``la, lb, lT[b, :lcount[b]]``. A band finds a pair among the at most
    ``BAND_PARTNERS`` partners it lists for the lower cell (``partner``, ``pslot``,
    ``npart``: ``(band, cell, BAND_PARTNERS)`` and ``(band, cell)`` work arrays, ``npart``
    zero on entry and on return). ``lcount[b] = -1``: band ``b`` had more pairs than
    ``la`` holds or a cell more partners."""
    NY, NX = cnt.shape
    cap = la.shape[1]
    maxk = occ.shape[2]
    sx = 0.5 / hx
    sy = 0.5 / hy
    for bb in prange(nb):
        r0, r1 = _band(bb, nb, NY)
        gx = np.empty(maxk, dtype=np.float64)
        gy = np.empty(maxk, dtype=np.float64)
        f = np.empty(maxk, dtype=np.float64)
        npair = 0
        overflow = False
        for j in range(r0, r1):
            for k in range(NX):
                m = cnt[j, k]
                if m < 2:
                    continue
                _point_fields(phi, occ, j, k, m, oy, ox, sx, sy, f, gx, gy)
                for q in range(m):
                    a = occ[j, k, q]
                    for r in range(q + 1, m):
                        b = occ[j, k, r]
                        lo, hi = (a, b) if a < b else (b, a)
                        p = -1
                        for e in range(npart[bb, lo]):
                            if partner[bb, lo, e] == hi:
                                p = pslot[bb, lo, e]
                                break
                        if p < 0:
                            e = npart[bb, lo]
                            if npair == cap or e == BAND_PARTNERS:
                                overflow = True
                                continue
                            p = npair
                            partner[bb, lo, e] = hi
                            pslot[bb, lo, e] = p
                            npart[bb, lo] = e + 1
                            la[bb, p] = lo
                            lb[bb, p] = hi
                            lT[bb, p, 0] = 0.0
                            lT[bb, p, 1] = 0.0
                            lT[bb, p, 2] = 0.0
                            npair += 1
                        _add_pair_terms(lT[bb], p, c, f, gx, gy, q, r)
        for p in range(npair):
            npart[bb, la[bb, p]] = 0
        lcount[bb] = -1 if overflow else npair


@_jit
def _merge_band_pairs(la, lb, lT, lcount, slot, pa, pb, T):
    """The pairs of :func:`_pair_stiffness_bands`' bands as one list, band after band
    (the serial pass's order of first meeting), each pair's terms the sum of its bands'
    (``slot`` as in :func:`pair_stiffness`). Returns the number of pairs, or ``-1``
    when more than ``len(pa)``."""
    cap = pa.shape[0]
    npair = 0
    overflow = False
    for bb in range(lcount.shape[0]):
        for e in range(lcount[bb]):
            lo, hi = la[bb, e], lb[bb, e]
            p = slot[lo, hi]
            if p < 0:
                if npair == cap:
                    overflow = True
                    continue
                p = npair
                _new_pair(slot, pa, pb, T, lo, hi, p)
                npair += 1
            T[p, 0] += lT[bb, e, 0]
            T[p, 1] += lT[bb, e, 1]
            T[p, 2] += lT[bb, e, 2]
    for p in range(npair):
        slot[pa[p], pb[p]] = -1
    return -1 if overflow else npair


@_jit
def psd_part_pairs(T, npair, kxx, kxy, kyy):
    """The positive semi-definite part of ``-T[p]`` (symmetric 2x2 tensors ``(xx, xy,
    yy)``, :func:`pair_stiffness`'s) for ``p < npair`` into ``kxx, kxy, kyy[p]``: the
    expression of :func:`spectralcells.coupling.psd_part`, pair by pair (about 700
    pairs on the paper's layer, where NumPy's 30 array operations took 0.09 ms)."""
    for p in range(npair):
        xx, xy, yy = -T[p, 0], -T[p, 1], -T[p, 2]
        mean = 0.5 * (xx + yy)
        rad = math.sqrt((0.5 * (xx - yy)) ** 2 + xy * xy)
        l1, l2 = mean + rad, mean - rad
        ux, uy = xy, l1 - xx
        vx, vy = l1 - yy, xy
        if vx * vx + vy * vy > ux * ux + uy * uy:
            ux, uy = vx, vy
        norm = math.hypot(ux, uy)
        if norm == 0.0:
            ux, uy = 1.0, 0.0
        else:
            ux, uy = ux / norm, uy / norm
        p1, p2 = max(l1, 0.0), max(l2, 0.0)
        kxx[p] = p1 * ux * ux + p2 * uy * uy
        kxy[p] = (p1 - p2) * ux * uy
        kyy[p] = p1 * uy * uy + p2 * ux * ux


@_jit
def rigid_cg(a, b, kxx, kxy, kyy, xi, dt, rhs, x, tol, maxit):
    """Solves ``(xi + dt L) x = rhs`` by conjugate gradients with a Jacobi
    preconditioner, ``L = sum_p (e_a - e_b)(e_a - e_b)^T (x) K_p`` over the pairs
    ``p = (a[p], b[p])`` with 2x2 tensors ``(kxx, kxy, kyy)[p]``; vectors interleave
    ``(x_0, y_0, x_1, ...)``. ``x`` holds the start and the result; stops when the
    residual norm falls below ``tol |rhs|``. Returns the iterations used."""
    n2 = rhs.shape[0]
    npair = a.shape[0]
    diag = np.full(n2, xi)
    for p in range(npair):
        diag[2 * a[p]] += dt * kxx[p]
        diag[2 * a[p] + 1] += dt * kyy[p]
        diag[2 * b[p]] += dt * kxx[p]
        diag[2 * b[p] + 1] += dt * kyy[p]
    r = np.empty(n2)
    Ap = np.empty(n2)
    z = np.empty(n2)
    d = np.empty(n2)

    def apply(v, out):
        for i in range(n2):
            out[i] = xi * v[i]
        for p in range(npair):
            i, j = 2 * a[p], 2 * b[p]
            ux = v[i] - v[j]
            uy = v[i + 1] - v[j + 1]
            fx = dt * (kxx[p] * ux + kxy[p] * uy)
            fy = dt * (kxy[p] * ux + kyy[p] * uy)
            out[i] += fx
            out[i + 1] += fy
            out[j] -= fx
            out[j + 1] -= fy

    apply(x, Ap)
    bnorm = 0.0
    for i in range(n2):
        r[i] = rhs[i] - Ap[i]
        bnorm += rhs[i] * rhs[i]
    stop = tol * tol * bnorm
    rz = 0.0
    rr = 0.0
    for i in range(n2):
        z[i] = r[i] / diag[i]
        d[i] = z[i]
        rz += r[i] * z[i]
        rr += r[i] * r[i]
    it = 0
    while rr > stop and it < maxit:
        apply(d, Ap)
        dAd = 0.0
        for i in range(n2):
            dAd += d[i] * Ap[i]
        alpha = rz / dAd
        rr = 0.0
        rz_new = 0.0
        for i in range(n2):
            x[i] += alpha * d[i]
            r[i] -= alpha * Ap[i]
            z[i] = r[i] / diag[i]
            rz_new += r[i] * z[i]
            rr += r[i] * r[i]
        beta = rz_new / rz
        rz = rz_new
        for i in range(n2):
            d[i] = z[i] + beta * d[i]
        it += 1
    return it


# ----------------------------------------------------------------------------------------
# diagnostics

@_jit
def one_cell_terms(phi, a, wk2):
    """The one-cell sums of :func:`spectralcells.physics.free_energy` on any grid (the
    box or each cell's window): ``(sum_i int 4 phi_i^2 (1-phi_i)^2 / dA, sum_i int
    |grad phi_i|^2)``, one pass over the fields and one over the spectra, summed in
    double precision. ``a``: the spectra as interleaved real views, ``wk2 =
    interleave(parseval_w k^2)``."""
    n, ny, nx = phi.shape
    well = 0.0
    for i in range(n):
        for j in range(ny):
            for k in range(nx):
                f = np.float64(phi[i, j, k])
                g = f * (1.0 - f)
                well += g * g
    nk2 = a.shape[2]
    grad2 = 0.0
    for i in range(n):
        for j in range(ny):
            for k in range(nk2):
                p = np.float64(a[i, j, k])
                grad2 += wk2[j, k] * p * p
    return 4.0 * well, grad2


@_jit
def free_energy_terms(phi, a, wk2):
    """The sums behind :func:`spectralcells.physics.free_energy` on the box, in two
    passes over the fields and two over the spectra (no temporaries the size of the
    fields): ``(sum_i int 4 phi_i^2 (1-phi_i)^2 / dA, sum_i int |grad phi_i|^2,
    int |grad sum_i phi_i|^2, sum_points (Q^2 - Q4))`` with ``Q = sum_i phi_i^2``,
    ``Q4 = sum_i phi_i^4``; the first two from :func:`one_cell_terms`."""
    n, ny, nx = phi.shape
    well, grad2 = one_cell_terms(phi, a, wk2)
    Q = np.zeros((ny, nx))
    Q4 = np.zeros((ny, nx))
    for i in range(n):
        for j in range(ny):
            for k in range(nx):
                f = phi[i, j, k]
                f2 = f * f
                Q[j, k] += f2
                Q4[j, k] += f2 * f2
    rep = 0.0
    for j in range(ny):
        for k in range(nx):
            rep += Q[j, k] * Q[j, k] - Q4[j, k]
    nk2 = a.shape[2]
    S = np.zeros((ny, nk2))
    for i in range(n):
        for j in range(ny):
            for k in range(nk2):
                S[j, k] += a[i, j, k]
    gS = 0.0
    for j in range(ny):
        for k in range(nk2):
            gS += wk2[j, k] * S[j, k] * S[j, k]
    return well, grad2, gS, rep


@_jit
def range_and_outside(phi, lo, hi, outside):
    """The divergence guard's passes over the fields as one: per cell ``lo, hi`` (min
    and max; both NaN where a value is NaN or infinite, as NumPy's would be) and
    ``outside = sum phi^2`` over the points where ``phi < 1/2`` (the ``leak`` check),
    summed in double precision."""
    n, ny, nx = phi.shape
    for i in range(n):
        a = np.inf
        b = -np.inf
        s = 0.0
        z = 0.0        # stays 0 unless a value is NaN or infinite (f * 0 is then NaN)
        for j in range(ny):
            for k in range(nx):
                f = np.float64(phi[i, j, k])
                z += f * 0.0
                a = min(a, f)
                b = max(b, f)
                s += f * f * (f < 0.5)     # branch-free, so that the loop vectorises
        lo[i] = a if z == 0.0 else np.nan
        hi[i] = b if z == 0.0 else np.nan
        outside[i] = s


@_jit
def shell_powers(phih, mid, top, pm, pt):
    """``pm_i = sum mid |phih_i|^2``, ``pt_i = sum top |phih_i|^2`` (the grid-scale
    check's two shells, ``mid, top`` ``(ny, nkx)`` weights) in one pass over the spectra."""
    n, ny, nk = phih.shape
    for i in range(n):
        a = 0.0
        b = 0.0
        for j in range(ny):
            for k in range(nk):
                p = phih[i, j, k]
                p2 = np.float64(p.real) ** 2 + np.float64(p.imag) ** 2
                a += mid[j, k] * p2
                b += top[j, k] * p2
        pm[i] = a
        pt[i] = b



# ----------------------------------------------------------------------------------------
# the explicit pass on any geometry: cell i's field point (j, k) is the box point
# (oy[i] + j, ox[i] + k), periodically wrapped; the whole box is the geometry whose
# windows are the box at origin 0. The pointwise coefficients come from
# :mod:`spectralcells.terms` (``poly`` per cell, ``q, ls, l``): no term is written here.

@_jit
def _wrap(o, j, n):
    g = o + j
    return g - n if g >= n else g


@_jit
def _pieces(o, w, n):
    """A window row of ``w`` points from box column ``o`` as at most two contiguous
    pieces of the box row: window columns ``[0, s)`` are box columns ``o + k``, ``[s,
    w)`` are ``o + k - n``. Returns ``s``. Loops over a piece index the box with the
    affine ``np.uintp(k + off)``, which the compiler vectorises: a wrap per point, or a
    signed index (which numba checks for negative values), does not; on the paper's
    box the scatter took 2.3 times as long with either."""
    return min(w, n - o)


def _inline(fn):
    """A helper compiled into each kernel that calls it (numba inlines its IR), so it
    takes the caller's flags and costs nothing over the loop written out in place."""
    if numba is None:
        return fn
    return numba.njit(inline="always")(fn)


@_inline
def _sum_row(phi, lap, i, j, gj, o, NX, dxx, dxy, adh, stress, pressure, Q, Q4, S, LS, T,
             SXX, SXY):
    """Adds row ``j`` of cell ``i`` (box row ``gj``, first box column ``o``) to the sums
    of :func:`cell_sums`; the serial pass and the one partitioned into bands share it."""
    wx = phi.shape[2]
    split = _pieces(o, wx, NX)
    for piece in range(2):
        k0, k1 = (0, split) if piece == 0 else (split, wx)
        off = o if piece == 0 else o - NX
        if pressure:
            for k in range(k0, k1):
                gk = np.uintp(k + off)
                f = phi[i, j, k]
                f2 = f * f
                Q[gj, gk] += f2
                Q4[gj, gk] += f2 * f2
                if adh:
                    lp = lap[i, j, k]
                    S[gj, gk] += f
                    LS[gj, gk] += lp
                    T[gj, gk] += f * lp
        else:     # what the pointwise rate reads: sum phi^2 (and sum lap phi)
            for k in range(k0, k1):
                gk = np.uintp(k + off)
                f = phi[i, j, k]
                Q[gj, gk] += f * f
                if adh:
                    LS[gj, gk] += lap[i, j, k]
        if stress:
            # a loop of its own: in the one above it costs the box's scatter a sixth
            # more, although never taken there
            for k in range(k0, k1):
                gk = np.uintp(k + off)
                f = phi[i, j, k]
                SXX[gj, gk] += dxx * f
                SXY[gj, gk] += dxy * f


@_jit
def cell_sums(phi, lap, oy, ox, order, Dxx, Dxy, adh, stress, pressure, NY, NX):
    """The sums over cells that the interactions need, scattered onto the ``NY x NX``
    box: returns ``(Q, Q4, S, LS, T, SXX, SXY)``, ``Q = sum phi^2``; with ``pressure``
    (what :func:`pressure` reads) ``Q4 = sum phi^4``; with ``adh``: ``LS = sum lap
    phi``, and with ``pressure`` ``S = sum phi``, ``T = sum phi lap phi``; with
    ``stress``: ``SXX = sum D_xx,i phi_i``, ``SXY = sum D_xy,i phi_i`` (the arrays not
    asked for are ``Q``). Without ``pressure`` (the pointwise formulation reads ``Q``
    and ``LS`` only) the pass adds two sums per point instead of five. Cells are visited in ``order`` (a permutation; on windows
    neighbours in space one after the other keep the box arrays' lines in cache on large
    boxes). The sums are allocated here: arrays the compiler knows to overlap nothing
    make the box's scatter a sixth faster than arrays passed in."""
    n, wy, wx = phi.shape
    Q = np.zeros((NY, NX), dtype=phi.dtype)
    Q4 = S = LS = T = SXX = SXY = Q
    if pressure:
        Q4 = np.zeros((NY, NX), dtype=phi.dtype)
    if adh:
        LS = np.zeros((NY, NX), dtype=phi.dtype)
    if adh and pressure:
        S = np.zeros((NY, NX), dtype=phi.dtype)
        T = np.zeros((NY, NX), dtype=phi.dtype)
    if stress:
        SXX = np.zeros((NY, NX), dtype=phi.dtype)
        SXY = np.zeros((NY, NX), dtype=phi.dtype)
    for ii in range(n):
        i = np.uintp(order[ii])
        dxx = Dxx[i]
        dxy = Dxy[i]
        for j in range(wy):
            _sum_row(phi, lap, i, j, np.uintp(_wrap(oy[i], j, NY)), ox[i], NX, dxx, dxy,
                     adh, stress, pressure, Q, Q4, S, LS, T, SXX, SXY)
    return Q, Q4, S, LS, T, SXX, SXY


@_jit
def _band(b, nb, NY):
    """Box rows ``[r0, r1)`` of band ``b`` of ``nb``."""
    return (b * NY) // nb, ((b + 1) * NY) // nb


@_rows
def _cell_sums_bands(phi, lap, oy, ox, order, Dxx, Dxy, adh, stress, pressure, NY, NX,
                     nb):
    """:func:`cell_sums` partitioned into ``nb`` bands of box rows, one per thread: each
    thread owns a band of the sums and visits every cell in ``order``, adding the rows
    of its window that fall in the band, so every point gets its terms in the serial
    kernel's order (the same numbers, bit for bit). A thread reads each window's rows
    one after the other, as the serial pass does, where visiting box row after box row
    (each row's covering cells) read 233 windows a row at a time: alone, at two threads,
    the bands ran 1.3-1.9 times as fast as the serial pass and the rows 1.0-1.3; in the
    step both gain little (docs/performance.md, "Where the two-thread step loses")."""
    n, wy, wx = phi.shape
    Q = np.zeros((NY, NX), dtype=phi.dtype)
    Q4 = S = LS = T = SXX = SXY = Q
    if pressure:
        Q4 = np.zeros((NY, NX), dtype=phi.dtype)
    if adh:
        LS = np.zeros((NY, NX), dtype=phi.dtype)
    if adh and pressure:
        S = np.zeros((NY, NX), dtype=phi.dtype)
        T = np.zeros((NY, NX), dtype=phi.dtype)
    if stress:
        SXX = np.zeros((NY, NX), dtype=phi.dtype)
        SXY = np.zeros((NY, NX), dtype=phi.dtype)
    for b in prange(nb):
        r0, r1 = _band(b, nb, NY)
        for ii in range(n):
            i = np.uintp(order[ii])
            for j in range(wy):
                gj = _wrap(oy[i], j, NY)
                if r0 <= gj < r1:
                    _sum_row(phi, lap, i, j, np.uintp(gj), ox[i], NX, Dxx[i], Dxy[i], adh,
                             stress, pressure, Q, Q4, S, LS, T, SXX, SXY)
    return Q, Q4, S, LS, T, SXX, SXY


@_rows
def _cover_bands(phi, oy, ox, order, thr, cnt, occ, nb):
    """The point cover of :func:`local_rate` (``cover``) partitioned into ``nb`` bands
    of box rows, as :func:`_cell_sums_bands`: each point lists its cells in ``order``,
    as the serial pass does. Returns the count of ignored entries."""
    n, wy, wx = phi.shape
    NY, NX = cnt.shape
    dropped = 0
    for b in prange(nb):
        r0, r1 = _band(b, nb, NY)
        for row in range(r0, r1):
            for k in range(NX):
                cnt[row, k] = 0
        for ii in range(n):
            i = order[ii]
            for j in range(wy):
                gj = _wrap(oy[i], j, NY)
                if r0 <= gj < r1:
                    dropped += _cover_row(phi, i, j, gj, ox[i], NX, thr, cnt, occ)
    return dropped


@_jit
def pressure(Q, Q4, S, LS, T, c_qq, c_q4, c_sls, c_t, adh, P):
    """``P = c_qq Q^2 + c_q4 Q4 (+ c_sls S LS + c_t T, with adh)`` on the box, the
    interaction pressure ``sum_j phi_j dF_int/dphi_j`` of
    :meth:`spectralcells.terms.Terms.pressure` from the sums of :func:`cell_sums`."""
    NY, NX = Q.shape
    for j in range(NY):
        for k in range(NX):
            q = Q[j, k]
            p = c_qq * q * q + c_q4 * Q4[j, k]
            if adh:
                p += c_sls * S[j, k] * LS[j, k] + c_t * T[j, k]
            P[j, k] = p


def local_rate(phi, lap, oy, ox, order, poly, q, ls, l, Q, LS, Gx, Gy, coupled, dA,
               rate, fx, fy, cover, thr, cnt, occ):
    """The explicit pointwise rate and the rigid cells' forces (``velocity = "cell"``).

    ``rate_i = -(c0_i + c1_i f + c2_i f^2 + c3_i f^3 + q f Q + ls LS + l lap phi_i)``,
    ``f = phi_i``, the pointwise form of :mod:`spectralcells.terms` (``poly`` ``(cell,
    4)``; ``Q``, ``LS`` box fields read at the cell's points, read only when ``q`` (with
    ``coupled``), ``ls`` are nonzero; ``lap`` only when ``l`` is). With ``coupled``, in
    the same pass ``fx_i = int phi_i Gx``, ``fy_i = int phi_i Gy``: the force field
    ``G = div sigma_D - grad P`` on the box projected on the cell; without, ``fx, fy``
    are untouched. With ``cover`` (and ``coupled``), also the coupling's cover of box
    points (:func:`cover_points`; returns its count of ignored entries). ``rate`` may
    be the array ``lap`` (each point is read before it is written)."""
    n, wy, wx = phi.shape
    NY, NX = Q.shape
    dropped = 0
    if cover:
        cnt[:, :] = 0
    use_q = coupled and q != 0.0
    use_ls = ls != 0.0
    use_lap = l != 0.0
    for ii in prange(n):
        i = np.uintp(order[ii])
        c0 = poly[i, 0]
        c1 = poly[i, 1]
        c2 = poly[i, 2]
        c3 = poly[i, 3]
        split = _pieces(ox[i], wx, NX)
        sx = 0.0
        sy = 0.0
        for j in range(wy):
            gj = np.uintp(_wrap(oy[i], j, NY))
            for piece in range(2):
                k0, k1 = (0, split) if piece == 0 else (split, wx)
                off = ox[i] if piece == 0 else ox[i] - NX
                if coupled:
                    for k in range(k0, k1):
                        gk = np.uintp(k + off)
                        f = phi[i, j, k]
                        d = c0 + f * (c1 + f * (c2 + f * c3))
                        if use_q:
                            d += q * f * Q[gj, gk]
                        if use_ls:
                            d += ls * LS[gj, gk]
                        if use_lap:
                            d += l * lap[i, j, k]
                        rate[i, j, k] = -d
                        sx += f * Gx[gj, gk]
                        sy += f * Gy[gj, gk]
                else:
                    for k in range(k0, k1):
                        gk = np.uintp(k + off)
                        f = phi[i, j, k]
                        d = c0 + f * (c1 + f * (c2 + f * c3))
                        if use_ls:
                            d += ls * LS[gj, gk]
                        if use_lap:
                            d += l * lap[i, j, k]
                        rate[i, j, k] = -d
            if cover and coupled:
                dropped += _cover_row(phi, i, j, gj, ox[i], NX, thr, cnt, occ)
        if coupled:
            fx[i] = sx * dA
            fy[i] = sy * dA
    return dropped


local_rate, _local_rate_parallel = _both(local_rate)


def local_rate_pointwise(phi, lap, gx, gy, oy, ox, order, poly, q, ls, l, dls, dl, Q, LS,
                         Fx, Fy, ax, ay, stress, polar, mob, rate, speed2):
    """The explicit rate of eq. 1 with the paper's pointwise velocity (eq. 2,
    ``velocity = "local"``):

    ``rate_i = -dF_exp - mob v_i . grad phi_i``, ``v_i = dF_i grad phi_i + a_i phi_i +
    div sigma_D``, where ``dF_exp = loc + ls LS + l lap phi_i`` is the explicit terms'
    ``dF/dphi_i`` and ``dF_i = loc + dls LS + dl lap phi_i`` the whole one, ``loc = c0_i
    + c1_i f + c2_i f^2 + c3_i f^3 + q f Q`` (the pointwise form of
    :mod:`spectralcells.terms`; ``Q``, ``LS`` read only when ``q``, resp. ``ls`` or
    ``dls``, are nonzero). ``Fx, Fy``: ``div sigma_D`` on the box (``stress``); ``ax,
    ay`` the polar force per cell (``polar``); ``mob`` the mobility ``1/xi``. ``rate``
    may be the array ``lap``. ``speed2`` ``(cell,)`` receives each cell's largest
    ``|v_i|^2`` on its support ``phi_i > SUPPORT`` (the step's largest displacement,
    :attr:`spectralcells.scene.Time.max_displacement`)."""
    n, wy, wx = phi.shape
    NY, NX = Q.shape
    use_q = q != 0.0
    use_ls = ls != 0.0 or dls != 0.0
    for ii in prange(n):
        i = np.uintp(order[ii])
        c0 = poly[i, 0]
        c1 = poly[i, 1]
        c2 = poly[i, 2]
        c3 = poly[i, 3]
        # read even when unused (then any per-cell array of the fields' precision): a
        # literal 0.0 would type them, and every product with them, as double
        axi = ax[i]
        ayi = ay[i]
        s2 = 0.0
        split = _pieces(ox[i], wx, NX)
        for j in range(wy):
            gj = np.uintp(_wrap(oy[i], j, NY))
            for piece in range(2):
                k0, k1 = (0, split) if piece == 0 else (split, wx)
                off = ox[i] if piece == 0 else ox[i] - NX
                for k in range(k0, k1):
                    gk = np.uintp(k + off)
                    f = phi[i, j, k]
                    lp = lap[i, j, k]
                    ux = gx[i, j, k]
                    uy = gy[i, j, k]
                    loc = c0 + f * (c1 + f * (c2 + f * c3))
                    if use_q:
                        loc += q * f * Q[gj, gk]
                    r = -(loc + l * lp)
                    dF = loc + dl * lp
                    if use_ls:
                        s = LS[gj, gk]
                        r -= ls * s
                        dF += dls * s
                    vx = dF * ux
                    vy = dF * uy
                    if polar:
                        vx += axi * f
                        vy += ayi * f
                    if stress:
                        vx += Fx[gj, gk]
                        vy += Fy[gj, gk]
                    rate[i, j, k] = r - mob * (vx * ux + vy * uy)
                    if f > SUPPORT:
                        s2 = max(s2, vx * vx + vy * vy)
        speed2[i] = mob * mob * s2


local_rate_pointwise, _local_rate_pointwise_parallel = _both(local_rate_pointwise)


# ----------------------------------------------------------------------------------------
# the kernels for a number of threads

_NO_SOLVE = np.ones((1, 1))


def _solving(inv_d):
    """``(solve, inv_d)`` for the rhs kernels' last pass: a placeholder when the pass
    does not solve (one type for numba either way)."""
    return (False, _NO_SOLVE) if inv_d is None else (True, inv_d)


class Kernels:
    """The fused kernels of the step for ``threads`` threads, under the names and
    signatures of the module's functions (the numba backend's :attr:`kernels`).

    One thread: the module's serial kernels themselves. More: each kernel's loop over
    cells runs on numba's threads, and what sums over cells into one array (the box's
    sums, the point cover, the active-stress spectra, the rank-one solve's total) runs as
    a pass of its own partitioned by rows (the box's sums and the cover: by bands of
    rows, one per thread), each thread owning rows of the result and adding the cells
    in the serial order, so nothing races and those sums are the
    serial ones bit for bit; per-cell integrals (areas, ``D``, forces) may be
    vectorised differently, to round-off (``tests/test_parallel.py``). The number of numba threads is set, for the calling
    thread, to ``threads`` (at most ``NUMBA_NUM_THREADS``, the cores by default) before
    every parallel kernel; FFTW's threads are the plans' own
    (:meth:`spectralcells.grid.Grid.new_plan`)."""

    def __init__(self, threads: int = 1):
        self.threads = max(1, int(threads))
        self.parallel = AVAILABLE and self.threads > 1
        self._n = min(self.threads, numba.config.NUMBA_NUM_THREADS) if self.parallel else 1
        self._pair_work = None

    def _go(self):
        numba.set_num_threads(self._n)

    def prepare_spectra(self, a, scale, k2, wxx, wxy, w, phi_in, lap_in, want_lap,
                        Dxx, Dxy, area, sxx, sxy, c_stress, want_stress):
        if not self.parallel:
            return prepare_spectra(a, scale, k2, wxx, wxy, w, phi_in, lap_in, want_lap,
                                   Dxx, Dxy, area, sxx, sxy, c_stress, want_stress)
        self._go()
        _prepare_spectra_parallel(a, scale, k2, wxx, wxy, w, phi_in, lap_in, want_lap,
                                  Dxx, Dxy, area, sxx, sxy, c_stress, False)
        if want_stress:
            _stress_rows(a, Dxx, Dxy, c_stress, sxx, sxy)

    def gradient_inputs(self, *args):
        if not self.parallel:
            return gradient_inputs(*args)
        self._go()
        return _gradient_inputs_parallel(*args)

    def cell_sums(self, phi, lap, oy, ox, order, Dxx, Dxy, adh, stress, pressure, NY, NX):
        args = (phi, lap, oy, ox, order, Dxx, Dxy, adh, stress, pressure, NY, NX)
        if not self.parallel:
            return cell_sums(*args)
        self._go()
        return _cell_sums_bands(*args, self._n)

    @staticmethod
    def pressure(*args):
        # one pass over one box field: not worth a thread
        return pressure(*args)

    def local_rate(self, phi, lap, oy, ox, order, poly, q, ls, l, Q, LS, Gx, Gy, coupled,
                   dA, rate, fx, fy, cover, thr, cnt, occ):
        if not self.parallel:
            return local_rate(phi, lap, oy, ox, order, poly, q, ls, l, Q, LS, Gx, Gy,
                              coupled, dA, rate, fx, fy, cover, thr, cnt, occ)
        self._go()
        dropped = 0
        if cover and coupled:
            dropped = _cover_bands(phi, oy, ox, order, thr, cnt, occ, self._n)
        elif cover:
            cnt[:, :] = 0      # as the serial pass: an empty cover
        _local_rate_parallel(phi, lap, oy, ox, order, poly, q, ls, l, Q, LS, Gx, Gy,
                             coupled, dA, rate, fx, fy, False, thr, cnt, occ)
        return dropped

    def local_rate_pointwise(self, *args):
        if not self.parallel:
            return local_rate_pointwise(*args)
        self._go()
        return _local_rate_pointwise_parallel(*args)

    def advect_explicit(self, *args):
        if not self.parallel:
            return advect_explicit(*args)
        self._go()
        return _advect_explicit_parallel(*args)

    def shift_axpy(self, out, first, u, cu, N, cN, ex, ey, shift, total, want_total,
                   inv_d=None):
        solve, inv_d = _solving(inv_d)
        if not self.parallel:
            return shift_axpy(out, first, u, cu, N, cN, ex, ey, shift, total, want_total,
                              inv_d, solve)
        self._go()
        _shift_axpy_parallel(out, first, u, cu, N, cN, ex, ey, shift, total, False, inv_d,
                             solve)
        if want_total:
            _sum_rows(out, total)

    def carry_axpy(self, out, first, u0, cu0, N0, cN0, u0_out, N0_out, u1, cu1, N1, cN1,
                   move1, ex, ey, total, want_total, inv_d=None):
        solve, inv_d = _solving(inv_d)
        args = (out, first, u0, cu0, N0, cN0, u0_out, N0_out, u1, cu1, N1, cN1, move1,
                ex, ey, total)
        if not self.parallel:
            return carry_axpy(*args, want_total, inv_d, solve)
        self._go()
        _carry_axpy_parallel(*args, False, inv_d, solve)
        if want_total:
            _sum_rows(out, total)

    def shift_axpy_inplace(self, u, cu, N, cN, ex, ey, shift, total, want_total,
                           inv_d=None):
        solve, inv_d = _solving(inv_d)
        if not self.parallel:
            return shift_axpy_inplace(u, cu, N, cN, ex, ey, shift, total, want_total,
                                      inv_d, solve)
        self._go()
        _shift_axpy_inplace_parallel(u, cu, N, cN, ex, ey, shift, total, False, inv_d,
                                     solve)
        if want_total:
            _sum_rows(u, total)

    def pair_stiffness(self, phi, cnt, occ, c, hx, hy, slot, pa, pb, T, oy, ox):
        if not self.parallel:
            return pair_stiffness(phi, cnt, occ, c, hx, hy, slot, pa, pb, T, oy, ox)
        nb, n, cap = self._n, phi.shape[0], pa.shape[0]
        work = self._pair_work
        if work is None or work[0].shape != (nb, cap) or work[4].shape[1] != n:
            # per band: its pairs (cells, terms, count) and each cell's partners there
            work = self._pair_work = (
                np.zeros((nb, cap), np.int64), np.zeros((nb, cap), np.int64),
                np.zeros((nb, cap, 3)), np.zeros(nb, np.int64),
                np.zeros((nb, n, BAND_PARTNERS), np.int64),
                np.zeros((nb, n, BAND_PARTNERS), np.int64), np.zeros((nb, n), np.int64))
        la, lb, lT, lcount, partner, pslot, npart = work
        self._go()
        _pair_stiffness_bands(phi, cnt, occ, c, hx, hy, oy, ox, nb, la, lb, lT, lcount,
                              partner, pslot, npart)
        if (lcount < 0).any():     # a band overflowed: the serial pass says how
            return pair_stiffness(phi, cnt, occ, c, hx, hy, slot, pa, pb, T, oy, ox)
        return _merge_band_pairs(la, lb, lT, lcount, slot, pa, pb, T)

    @staticmethod
    def phase_powers(d, k1, m, out):
        # a few complex powers per cell (233 x 33 on the paper's windows): 0.04 ms on
        # one thread, 0.15 on two, where starting the threads is the time
        # (validation/step_profile.py)
        return phase_powers(d, k1, m, out)

    def solve_rank1(self, *args):
        if not self.parallel:
            return solve_rank1(*args)
        self._go()
        return _solve_rank1_parallel(*args)
