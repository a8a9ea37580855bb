"""Fused real- and Fourier-space kernels behind the cell formulation's time step.

Each kernel does in one pass over memory what :mod:`spectralcells.physics` writes as
several NumPy expressions (which allocate a temporary per operator). ``physics.py``
stays the readable reference; ``tests/test_kernels.py`` checks every kernel against it
to round-off. The loops run cell by cell: one cell's field (``ny x nx`` values, about
90 kB on the paper's grid) stays in cache while it is read several times.

The kernels are compiled by numba (``cache=True``, so a process pays the compile cost
only the first time a signature is seen on a machine). Without numba, ``AVAILABLE`` is
false and :class:`spectralcells.model.CellLayer` uses the NumPy expressions instead.

Shapes: ``phih`` ``(cell, ny, nkx)`` complex, ``phi`` ``(cell, ny, nx)`` real, per-cell
``(cell,)``, scalar fields ``(ny, nx)`` or ``(ny, nkx)``.
"""
from __future__ import annotations

import numpy as np

try:
    import numba

    AVAILABLE = True
except ImportError:  # numba is the optional ``fast`` extra
    numba = None
    AVAILABLE = False


def _jit(fn):
    if numba is None:
        return fn
    # Only reassociation (vectorised sums) and fused multiply-adds: results stay
    # deterministic for a given machine and agree with NumPy to round-off; no
    # finite-math assumptions, so a diverging run still shows its NaNs.
    return numba.njit(cache=True, nogil=True, boundscheck=False,
                      fastmath={"reassoc", "contract"})(fn)


# ----------------------------------------------------------------------------------------
# Fourier space, before the inverse transforms

@_jit
def prepare_spectra(a, scale, k2, wxx, wxy, w, phi_in, lap_in, want_lap,
                    Dxx, Dxy, area, sxx, sxy, zeta, want_stress):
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
    With ``want_stress``: ``sxx = -zeta sum_i Dxx_i phih_i``, likewise ``sxy``, the
    spectra of the active stress ``sigma_D = -zeta sum_i phi_i D_i`` (eq. 8), summed
    while cell ``i``'s spectrum is still in cache.
    """
    n, ny, nk = a.shape
    if want_stress:
        sxx[:, :] = 0.0
        sxy[:, :] = 0.0
    for i in range(n):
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
            cxx = -zeta * Dxx[i]
            cxy = -zeta * Dxy[i]
            for j in range(ny):
                for k in range(nk):
                    p = a[i, j, k]
                    sxx[j, k] += cxx * p
                    sxy[j, k] += cxy * p


def interleave(table):
    """A real per-wavenumber table ``(ny, nkx)`` repeated for the real and imaginary
    parts of a complex array viewed as real, ``(ny, 2 nkx)``."""
    return np.ascontiguousarray(np.repeat(table, 2, axis=-1))


# ----------------------------------------------------------------------------------------
# real space

@_jit
def interaction_pressure(phi, lap, kappa, lam, omega, P):
    """``P = sum_j phi_j dF_int/dphi_j`` (see :func:`physics.interaction_pressure`) and
    ``Q = sum_j phi_j^2``, in one pass over ``phi`` (and ``lap``, when ``omega != 0``).

    Returns ``Q``; ``P`` is written in place. Scratch sums ``S = sum phi``,
    ``lap S``, ``sum phi lap phi`` and ``sum phi^4`` live only inside the kernel."""
    n, ny, nx = phi.shape
    Q = np.zeros((ny, nx), dtype=phi.dtype)
    Q4 = np.zeros((ny, nx), dtype=phi.dtype)
    adh = omega != 0.0
    if adh:
        S = np.zeros((ny, nx), dtype=phi.dtype)
        LS = np.zeros((ny, nx), dtype=phi.dtype)
        T = np.zeros((ny, nx), dtype=phi.dtype)
    else:
        S = LS = T = Q
    for i in range(n):
        for j in range(ny):
            for k in range(nx):
                f = phi[i, j, k]
                f2 = f * f
                Q[j, k] += f2
                Q4[j, k] += f2 * f2
                if adh:
                    lp = lap[i, j, k]
                    S[j, k] += f
                    LS[j, k] += lp
                    T[j, k] += f * lp
    c_rep = 2.0 * kappa / lam
    c_adh = 2.0 * omega * lam
    for j in range(ny):
        for k in range(nx):
            q = Q[j, k]
            p = c_rep * (q * q - Q4[j, k])
            if adh:
                p -= c_adh * (S[j, k] * LS[j, k] - T[j, k])
            P[j, k] = p
    return Q


@_jit
def local_rate(phi, area, Q, Gx, Gy, coupled, gamma, lam, mu, kappa, R, dA,
               rate, fx, fy, cover, thr, cnt, occ):
    """Minus the explicit pointwise part of dF/dphi_i, and the cell forces.

    ``rate_i = -[8 gamma/lam phi_i (1-phi_i)(1-2phi_i)                 (bulk_ch)
                 - 4 mu/(pi R^2) (1 - A_i/(pi R^2)) phi_i            (area_term)
                 + 2 kappa/lam phi_i (Q - phi_i^2)]                  (repulsion_term)``

    and, with ``coupled``, in the same pass ``fx_i = int phi_i Gx``,
    ``fy_i = int phi_i Gy``: the force field ``G = div sigma_D - grad P`` projected on
    the cell. ``coupled`` false (one cell, no active stress) skips repulsion and
    forces and leaves ``fx, fy`` untouched; otherwise ``Q`` may be zeros
    (``kappa = 0``) and ``G`` zeros. With ``cover`` (and ``coupled``), also
    :func:`cover_points` in the same pass (returns its count of ignored entries)."""
    n, ny, nx = phi.shape
    dropped = 0
    if cover:
        cnt[:, :] = 0
    a0 = np.pi * R * R
    c_bulk = 8.0 * gamma / lam
    c_rep = 2.0 * kappa / lam
    for i in range(n):
        c_area = -(4.0 * mu / a0) * (1.0 - area[i] / a0)
        if coupled:
            sx = 0.0
            sy = 0.0
            for j in range(ny):
                for k in range(nx):
                    f = phi[i, j, k]
                    rate[i, j, k] = -(c_bulk * f * (1.0 - f) * (1.0 - 2.0 * f) + c_area * f
                                      + c_rep * f * (Q[j, k] - f * f))
                    sx += f * Gx[j, k]
                    sy += f * Gy[j, k]
                if cover:
                    dropped += _cover_row(phi, i, j, thr, cnt, occ)
            fx[i] = sx * dA
            fy[i] = sy * dA
        else:
            for j in range(ny):
                for k in range(nx):
                    f = phi[i, j, k]
                    rate[i, j, k] = -(c_bulk * f * (1.0 - f) * (1.0 - 2.0 * f) + c_area * f)
    return dropped


# ----------------------------------------------------------------------------------------
# Fourier space, after the forward transform and in the time step

@_jit
def advect_explicit(Nh, phih, ikx, iky, vx, vy):
    """``Nh_i -= (i kx vx_i + i ky vy_i) phih_i`` in place (explicit ``V_i . grad phi_i``)."""
    n, ny, nk = phih.shape
    for i in range(n):
        for j in range(ny):
            for k in range(nk):
                Nh[i, j, k] -= (ikx[k] * vx[i] + iky[j] * vy[i]) * phih[i, j, k]


@_jit
def shift_axpy(out, first, u, cu, N, cN, ex, ey, shift, total, want_total):
    """``out (=|+=) E (cu u + cN N)``, ``E_i = ey_i[:, None] ex_i[None, :]`` the exact
    translation ``exp(-i k . d_i)`` of :meth:`Grid.shift_factors`, built on the fly
    (``shift`` false: ``E = 1``). With ``want_total``, ``total = sum_i out_i`` (the
    rank-one solve's sum) on return."""
    n, ny, nk = u.shape
    if want_total:
        total[:, :] = 0.0
    for i in range(n):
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
            if want_total:
                for k in range(nk):
                    total[j, k] += out[i, j, k]


@_jit
def shift_axpy_inplace(u, cu, N, cN, ex, ey, shift, total, want_total):
    """:func:`shift_axpy` with ``out = u``, ``first`` true (one-step schemes): ``u <- E
    (cu u + cN N)`` in place, one complex value at a time."""
    n, ny, nk = u.shape
    if want_total:
        total[:, :] = 0.0
    for i in range(n):
        for j in range(ny):
            if shift:
                eyj = ey[i, j]
                for k in range(nk):
                    u[i, j, k] = (cu * u[i, j, k] + cN * N[i, j, k]) * (eyj * ex[i, k])
            else:
                for k in range(nk):
                    u[i, j, k] = cu * u[i, j, k] + cN * N[i, j, k]
            if want_total:
                for k in range(nk):
                    total[j, k] += u[i, j, k]


@_jit
def shift_into(out, u, ex, ey):
    """``out = E u`` (see :func:`shift_axpy`)."""
    n, ny, nk = u.shape
    for i in range(n):
        for j in range(ny):
            for k in range(nk):
                out[i, j, k] = u[i, j, k] * (ey[i, j] * ex[i, k])


@_jit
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
    for i in range(n):
        for j in range(ny):
            for k in range(nk):
                x[i, j, k] = (x[i, j, k] - t[j, k]) * inv_d[j, k]


# ----------------------------------------------------------------------------------------
# the implicit rigid-body velocity coupling (:mod:`spectralcells.coupling`)

@_jit
def _cover_row(phi, i, j, thr, cnt, occ):
    """Adds cell ``i`` to the cover of row ``j`` (see :func:`cover_points`); returns the
    number of entries beyond ``occ.shape[2]`` it had to ignore."""
    maxk = occ.shape[2]
    dropped = 0
    for k in range(phi.shape[2]):
        if phi[i, j, k] > thr:
            m = cnt[j, k]
            if m < maxk:
                occ[j, k, m] = i
                cnt[j, k] = m + 1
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
            dropped += _cover_row(phi, i, j, thr, cnt, occ)
    return dropped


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
    n, wy, wx = phi.shape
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
                        slot[lo, hi] = p
                        pa[p] = lo
                        pb[p] = hi
                        T[p, 0] = 0.0
                        T[p, 1] = 0.0
                        T[p, 2] = 0.0
                        npair += 1
                    w = c * f[q] * f[r] * (f[q] + f[r])
                    T[p, 0] += w * gx[q] * gx[r]
                    T[p, 1] += 0.5 * w * (gx[q] * gy[r] + gy[q] * gx[r])
                    T[p, 2] += w * gy[q] * gy[r]
    for p in range(npair):
        slot[pa[p], pb[p]] = -1
    return -1 if overflow else npair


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
def free_energy_terms(phi, a, wk2):
    """The sums behind :func:`spectralcells.physics.free_energy`, in one pass over the
    fields and one over the spectra (no temporaries the size of the fields):
    ``(sum_i int 4 phi_i^2 (1-phi_i)^2 / dA, sum_i int |grad phi_i|^2,
    int |grad sum_i phi_i|^2, sum_points (Q^2 - Q4))`` with ``Q = sum_i phi_i^2``,
    ``Q4 = sum_i phi_i^4``. ``a``: the spectra as interleaved real views,
    ``wk2 = interleave(parseval_w k^2)``."""
    n, ny, nx = phi.shape
    well = 0.0
    Q = np.zeros((ny, nx))
    Q4 = np.zeros((ny, nx))
    for i in range(n):
        for j in range(ny):
            for k in range(nx):
                f = phi[i, j, k]
                g = f * (1.0 - f)
                well += g * g
                f2 = f * f
                Q[j, k] += f2
                Q4[j, k] += f2 * f2
    rep = 0.0
    for j in range(ny):
        for k in range(nx):
            rep += Q[j, k] * Q[j, k] - Q4[j, k]
    nk2 = a.shape[2]
    S = np.zeros((ny, nk2))
    grad2 = 0.0
    for i in range(n):
        for j in range(ny):
            for k in range(nk2):
                p = a[i, j, k]
                grad2 += wk2[j, k] * p * p
                S[j, k] += p
    gS = 0.0
    for j in range(ny):
        for k in range(nk2):
            gS += wk2[j, k] * S[j, k] * S[j, k]
    return 4.0 * well, grad2, gS, rep


# ----------------------------------------------------------------------------------------
# per-cell windows (:mod:`spectralcells.windows`): cell i's window point (j, k) is the
# grid point (oy[i] + j, ox[i] + k), periodically wrapped

@_jit
def _wrap(o, j, n):
    g = o + j
    return g - n if g >= n else g


@_jit
def window_sums(phi, lap, oy, ox, order, Dxx, Dxy, adh, stress, Q, Q4, S, LS, T, SXX,
                SXY):
    """The sums over cells that the interactions need, scattered from the windows onto
    the grid (arrays ``(NY, NX)``, zeroed here): ``Q = sum phi^2``, ``Q4 = sum phi^4``;
    with ``adh``: ``S = sum phi``, ``LS = sum lap phi``, ``T = sum phi lap phi``; with
    ``stress``: ``SXX = sum D_xx,i phi_i``, ``SXY = sum D_xy,i phi_i`` (the active stress
    is ``-zeta`` times them). The windowed form of :func:`interaction_pressure`'s pass.
    Cells are visited in ``order`` (a permutation; neighbours in space one after the
    other keep the grid arrays' lines in cache on large boxes)."""
    n, wy, wx = phi.shape
    NY, NX = Q.shape
    Q[:, :] = 0.0
    Q4[:, :] = 0.0
    if adh:
        S[:, :] = 0.0
        LS[:, :] = 0.0
        T[:, :] = 0.0
    if stress:
        SXX[:, :] = 0.0
        SXY[:, :] = 0.0
    for ii in range(n):
        i = order[ii]
        dxx = Dxx[i]
        dxy = Dxy[i]
        for j in range(wy):
            gj = _wrap(oy[i], j, NY)
            for k in range(wx):
                gk = _wrap(ox[i], k, NX)
                f = phi[i, j, k]
                f2 = f * f
                Q[gj, gk] += f2
                Q4[gj, gk] += f2 * f2
                if adh:
                    lp = lap[i, j, k]
                    S[gj, gk] += f
                    LS[gj, gk] += lp
                    T[gj, gk] += f * lp
                if stress:
                    SXX[gj, gk] += dxx * f
                    SXY[gj, gk] += dxy * f


@_jit
def local_rate_windows(phi, lap, oy, ox, order, area, Q, LS, Gx, Gy, coupled, adh, gamma,
                       lam, mu, kappa, omega, stab, R, dA, rate, fx, fy, cover, thr, cnt,
                       occ):
    """:func:`local_rate` on windows, reading the grid sums at each window point, plus
    the explicit adhesion ``+2 omega lam (LS - lap phi_i) - 2 lam stab lap phi_i``
    (``adh``; windows in different frames cannot share the implicit rank-one solve,
    and ``stab`` is the part of the stabiliser of
    :func:`spectralcells.windows.adhesion_stabiliser` taken explicitly). ``rate`` may be the
    array ``lap`` (each point is read before it is written). The cover (``cnt, occ``)
    is of grid points. Cells are visited in ``order`` (see :func:`window_sums`). Returns
    the cover's count of ignored entries."""
    n, wy, wx = phi.shape
    NY, NX = Q.shape
    maxk = occ.shape[2]
    dropped = 0
    if cover:
        cnt[:, :] = 0
    a0 = np.pi * R * R
    c_bulk = 8.0 * gamma / lam
    c_rep = 2.0 * kappa / lam
    c_adh = 2.0 * omega * lam
    c_self = c_adh + 2.0 * lam * stab
    for ii in range(n):
        i = order[ii]
        c_area = -(4.0 * mu / a0) * (1.0 - area[i] / a0)
        sx = 0.0
        sy = 0.0
        for j in range(wy):
            gj = _wrap(oy[i], j, NY)
            for k in range(wx):
                gk = _wrap(ox[i], k, NX)
                f = phi[i, j, k]
                r = -(c_bulk * f * (1.0 - f) * (1.0 - 2.0 * f) + c_area * f)
                if coupled:
                    r -= c_rep * f * (Q[gj, gk] - f * f)
                    sx += f * Gx[gj, gk]
                    sy += f * Gy[gj, gk]
                    if cover and f > thr:
                        m = cnt[gj, gk]
                        if m < maxk:
                            occ[gj, gk, m] = i
                            cnt[gj, gk] = m + 1
                        else:
                            dropped += 1
                if adh:
                    r += c_adh * LS[gj, gk] - c_self * lap[i, j, k]
                rate[i, j, k] = r
        if coupled:
            fx[i] = sx * dA
            fy[i] = sy * dA
    return dropped


# ----------------------------------------------------------------------------------------
# the pointwise formulation (model.velocity = "local"), on the box or on windows

@_jit
def local_rate_pointwise(phi, lap, gx, gy, oy, ox, order, area, Q, LS, Fx, Fy, px, py,
                         rep, adh, adh_rate, stress, polar, gamma, lam, mu, kappa, omega,
                         stab, alpha, xi, R, rate):
    """The explicit rate of eq. 1 with the paper's pointwise velocity (eq. 2):

    ``rate_i = -dF_loc - v_i . grad phi_i``, ``xi v_i = dF_i grad phi_i + alpha phi_i
    p_i + div sigma_D``, where ``dF_loc`` is the pointwise part of ``dF/dphi_i`` (double
    well, area, repulsion with ``Q = sum phi^2``) and ``dF_i = dF_loc - 2 gamma lam
    lap phi_i - 2 omega lam (LS - lap phi_i)`` the whole functional derivative
    (``LS = sum lap phi``). With ``adh_rate`` (windows: adhesion is explicit in real
    space) the rate also gets ``+2 omega lam (LS - lap phi_i) - 2 lam stab lap phi_i``
    (see :func:`local_rate_windows`). ``Fx, Fy``: ``div sigma_D`` on the grid; ``px, py``
    the polarity. Cell ``i``'s window point ``(j, k)`` is grid point ``(oy_i + j, ox_i +
    k)`` (the whole box: origins 0). ``rate`` may be the array ``lap``."""
    n, wy, wx = phi.shape
    NY, NX = Q.shape
    a0 = np.pi * R * R
    c_bulk = 8.0 * gamma / lam
    c_rep = 2.0 * kappa / lam
    c_lap = 2.0 * gamma * lam
    c_adh = 2.0 * omega * lam
    c_stab = 2.0 * lam * stab
    inv_xi = 1.0 / xi
    for ii in range(n):
        i = order[ii]
        c_area = -(4.0 * mu / a0) * (1.0 - area[i] / a0)
        ax = alpha * px[i] if polar else 0.0
        ay = alpha * py[i] if polar else 0.0
        for j in range(wy):
            gj = _wrap(oy[i], j, NY)
            for k in range(wx):
                gk = _wrap(ox[i], k, NX)
                f = phi[i, j, k]
                lp = lap[i, j, k]
                ux = gx[i, j, k]
                uy = gy[i, j, k]
                loc = c_bulk * f * (1.0 - f) * (1.0 - 2.0 * f) + c_area * f
                if rep:
                    loc += c_rep * f * (Q[gj, gk] - f * f)
                r = -loc
                dF = loc - c_lap * lp
                if adh:
                    a = c_adh * (LS[gj, gk] - lp)
                    dF -= a
                    if adh_rate:
                        r += a - c_stab * lp
                vx = dF * ux
                vy = dF * uy
                if polar:
                    vx += ax * f
                    vy += ay * f
                if stress:
                    vx += Fx[gj, gk]
                    vy += Fy[gj, gk]
                rate[i, j, k] = r - inv_xi * (vx * ux + vy * uy)
