"""Implicit rigid-body velocity coupling of the cell formulation.

In the cell formulation every cell moves rigidly with ``xi V_i = F_i + alpha p_i``,
``F_i = int P grad phi_i + int phi_i div sigma_D`` (eqs. 1-2, with the interaction
pressure ``P``). Evaluating ``F_i`` at the start of the step and moving the cell by
``dt V_i`` is forward Euler for the cell positions: two overlapping cells push each
other apart with a stiffness ``k`` (per unit of relative displacement), and once
``dt k / xi`` exceeds about 2 their relative motion overshoots and reverses every step
(the "ringing" that limits ``dt`` on a confluent layer, ``validation/STABILITY.md``).

``numerics.coupling = "implicit"`` treats the positions backward-Euler-linearised
instead: with ``J = dF/dd`` the Jacobian of the forces with respect to rigid
displacements of the cells, ``xi (d^{n+1} - d^n)/dt = F(d^n) + J (d^{n+1} - d^n)``,
i.e. the step's velocity solves

    (xi - dt J) V = F^n + alpha p,

a sparse ``2N x 2N`` system (cells couple only to the cells they overlap). We apply it
to the velocity's increment over the previous step's ``V'``,
``(xi - dt J)(V - V') = F^n + alpha p - xi V'`` (see :meth:`RigidCoupling.velocities`):
then ``V - F/xi = O(dt (F - xi V')) = O(dt^2)``, so fixed points are unchanged and
SBDF2 and CNAB2 stay second order (``tests/test_coupling.py``).

``J`` only has to capture the stiff part, so it is approximated by the pair terms of the repulsion pressure, which dominate the overlap
forces: for two cells ``a, b`` the repulsion part of ``P`` is
``4 kappa/lam phi_a^2 phi_b^2`` and the exact Jacobian of ``F_a`` with respect to a
displacement of ``b`` is ``-C_ab``, ``C_ab = 8 kappa/lam int phi_a^2 phi_b grad phi_a
(x) grad phi_b``, with ``+C_ab`` with respect to ``a`` itself (translation
invariance). We use the symmetric part of ``(C_ab + C_ba^T)/2``, whose negative is
projected on the positive semi-definite 2x2 tensors, ``K_ab``: then

    -J ~ L = sum_{a<b} (e_a - e_b)(e_a - e_b)^T (x) K_ab

is a positive semi-definite graph Laplacian, ``xi + dt L`` is symmetric positive
definite for every ``dt`` (the linearised rigid motion is unconditionally stable),
and because ``L`` annihilates a common translation, ``sum_i V_i = sum_i F_i / xi``
exactly: the collective motion, and with it the polar self-propulsion of a flock, is
untouched; only relative motion of overlapping cells is damped where it is stiff.

Neglected in ``J``: three-cell terms of ``P`` at junctions, adhesion (``omega`` is two
orders below ``kappa`` at the paper's parameters) and the active stress, whose
Jacobian is not symmetric. On two overlapping cells ``K`` matches the numerical
Jacobian to 12 % at ``h = 1`` and 3 % at ``h = 0.5`` (its gradients are central
differences). Cost per step: the cover of the grid by cells (``phi > THRESHOLD``),
recorded during the local-rate pass of :mod:`spectralcells.kernels`, one pass over the
points where cells overlap (:func:`spectralcells.kernels.pair_stiffness`), and
conjugate gradients on ``2N`` unknowns (about 20 iterations): a few per cent of a step
(docs/performance.md).
"""
from __future__ import annotations

import numpy as np

from . import kernels as _kernels

COUPLINGS = ("explicit", "implicit")
THRESHOLD = 0.02     # a cell "covers" a point where phi > THRESHOLD
MAX_OVERLAP = 8      # cells counted per point (more than 4 only in broken states)
CG_TOL = 1e-13       # relative residual of the velocity solve
CG_MAXIT = 500


def pair_stiffness_reference(phi, c, hx, hy, thr=THRESHOLD):
    """NumPy reference of :func:`spectralcells.kernels.pair_stiffness` (and its
    fallback without numba): ``(cell, cell, 3)``, upper triangle filled, ``c`` the
    coefficient ``4 kappa/lam dA``."""
    n = phi.shape[0]
    gx = (np.roll(phi, -1, axis=2) - np.roll(phi, 1, axis=2)) / (2.0 * hx)
    gy = (np.roll(phi, -1, axis=1) - np.roll(phi, 1, axis=1)) / (2.0 * hy)
    cover = (phi > thr).reshape(n, -1).astype(np.float64)
    T = np.zeros((n, n, 3))
    for a, b in zip(*np.nonzero(np.triu(cover @ cover.T, k=1))):
        both = (phi[a] > thr) & (phi[b] > thr)
        w = np.where(both, c * phi[a] * phi[b] * (phi[a] + phi[b]), 0.0)
        T[a, b, 0] = np.sum(w * gx[a] * gx[b])
        T[a, b, 1] = 0.5 * np.sum(w * (gx[a] * gy[b] + gy[a] * gx[b]))
        T[a, b, 2] = np.sum(w * gy[a] * gy[b])
    return T


def psd_part(xx, xy, yy):
    """The positive semi-definite part of symmetric 2x2 tensors ``[[xx, xy], [xy, yy]]``
    (negative eigenvalues set to zero), componentwise arrays."""
    mean = 0.5 * (xx + yy)
    rad = np.sqrt((0.5 * (xx - yy)) ** 2 + xy * xy)
    l1, l2 = mean + rad, mean - rad            # l1 >= l2
    # eigenvector of l1: (xy, l1 - xx) or (l1 - yy, xy), whichever is longer
    ux, uy = xy, l1 - xx
    vx, vy = l1 - yy, xy
    use_v = vx * vx + vy * vy > ux * ux + uy * uy
    ux, uy = np.where(use_v, vx, ux), np.where(use_v, vy, uy)
    norm = np.hypot(ux, uy)
    iso = norm == 0.0                          # xx == yy, xy == 0: already diagonal
    norm = np.where(iso, 1.0, norm)
    ux, uy = np.where(iso, 1.0, ux / norm), np.where(iso, 0.0, uy / norm)
    p1, p2 = np.maximum(l1, 0.0), np.maximum(l2, 0.0)
    # p1 u u^T + p2 w w^T with w = u rotated by 90 degrees
    return (p1 * ux * ux + p2 * uy * uy, (p1 - p2) * ux * uy, p1 * uy * uy + p2 * ux * ux)


class RigidCoupling:
    """Solves ``(xi + dt L)(V - V') = F - xi V'`` for the step's cell velocities (module
    docstring).

    ``kappa, lam, xi``: model parameters; ``h = (hx, hy)`` the grid spacings; ``dA``
    the area element; ``dt`` the time step. ``cnt, occ`` are the buffers of
    :func:`spectralcells.kernels.cover_points`, which the fused explicit pass fills
    (then ``velocities(..., covered=True)``)."""

    def __init__(self, n_cells: int, kappa: float, lam: float, xi: float, dA: float,
                 h, dt: float, shape=None, kernels=None):
        self.n = int(n_cells)
        # the fused kernels to run (spectralcells.kernels.Kernels: their threads), else
        # the module's serial ones
        self.kernels = kernels if kernels is not None else _kernels
        self.c = 4.0 * kappa / lam * dA
        self.xi = float(xi)
        self.hx, self.hy = float(h[0]), float(h[1])
        self.dt = float(dt)
        self.pairs = 0          # overlapping pairs at the last solve (diagnostics)
        self.dropped = 0        # point entries beyond MAX_OVERLAP cells (ignored)
        self.iterations = 0     # conjugate-gradient iterations of the last solve
        self.cnt = self.occ = None
        # where each cell's field starts on the grid of the cover when the caller does
        # not say (fields on the whole grid)
        self._zero_origin = np.zeros((self.n, 2), np.int64)
        if _kernels.AVAILABLE and shape is not None:
            self.cnt = np.zeros(shape, np.int32)
            self.occ = np.zeros(tuple(shape) + (MAX_OVERLAP,), np.int32)
            self._slot = np.full((self.n, self.n), -1, np.int32)
            cap = 16 * self.n + 16          # ~3 neighbours per cell in a confluent layer
            self._pa = np.zeros(cap, np.int64)
            self._pb = np.zeros(cap, np.int64)
            self._T = np.zeros((cap, 3))
            self._K = np.zeros(3 * cap)     # the pairs' PSD stiffnesses, kxx kxy kyy

    def stiffness(self, phi, covered: bool = False, origin=None):
        """``(a, b, Kxx, Kxy, Kyy)``: the overlapping pairs ``a < b`` and their PSD
        stiffness tensors ``K_ab``. ``covered``: ``cnt, occ`` already filled for
        ``phi``; ``origin``: ``(cell, 2)`` grid points ``(y, x)`` where each field of
        ``phi`` starts on the cover's grid (per-cell windows; ``None``: fields on the
        whole grid)."""
        if self.cnt is not None:
            if not covered:
                self.dropped = int(_kernels.cover_points(phi, THRESHOLD, self.cnt, self.occ))
            o = self._zero_origin if origin is None else origin
            npair = self.kernels.pair_stiffness(phi, self.cnt, self.occ, self.c, self.hx,
                                                self.hy, self._slot, self._pa, self._pb,
                                                self._T, np.ascontiguousarray(o[:, 0]),
                                                np.ascontiguousarray(o[:, 1]))
            if npair < 0:          # more pairs than the buffers hold: grow and redo
                cap = 2 * len(self._pa)
                self._pa, self._pb = np.zeros(cap, np.int64), np.zeros(cap, np.int64)
                self._T = np.zeros((cap, 3))
                return self.stiffness(phi, covered=True, origin=origin)
            if len(self._K) < 3 * len(self._pa):
                self._K = np.zeros(3 * len(self._pa))
            kxx, kxy, kyy = (self._K[q * npair:(q + 1) * npair] for q in range(3))
            _kernels.psd_part_pairs(self._T, npair, kxx, kxy, kyy)
            self.pairs = npair
            return self._pa[:npair], self._pb[:npair], kxx, kxy, kyy
        T = pair_stiffness_reference(phi, self.c, self.hx, self.hy)
        a, b = np.nonzero(np.any(T != 0.0, axis=2))
        t = T[a, b]
        kxx, kxy, kyy = psd_part(-t[:, 0], -t[:, 1], -t[:, 2])
        self.pairs = len(a)
        return a, b, kxx, kxy, kyy

    def matrix(self, phi):
        """``xi + dt L`` as a sparse CSC matrix over ``(x_0, y_0, x_1, y_1, ...)``."""
        return self._assemble(*self.stiffness(phi))

    def _assemble(self, a, b, kxx, kxy, kyy):
        from scipy import sparse

        n2 = 2 * self.n
        dt = self.dt
        rows, cols, vals = [np.arange(n2)], [np.arange(n2)], [np.full(n2, self.xi)]
        for p, q, k in ((0, 0, kxx), (0, 1, kxy), (1, 0, kxy), (1, 1, kyy)):
            v = dt * k
            # diagonal blocks +K on (a, a) and (b, b), off-diagonal -K on (a, b), (b, a)
            rows += [2 * a + p, 2 * b + p, 2 * a + p, 2 * b + p]
            cols += [2 * a + q, 2 * b + q, 2 * b + q, 2 * a + q]
            vals += [v, v, -v, -v]
        return sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                         np.concatenate(cols))),
                                 shape=(n2, n2))

    def velocities(self, phi, fx, fy, v_prev=None, covered: bool = False, origin=None,
                   dropped: int = 0):
        """The step's cell velocities. ``phi``: the real fields; ``F = (fx, fy)``: the
        total forces (interaction, active and polar) on each cell; ``v_prev``: the
        previous step's velocities ``(2, cell)``, or ``None`` at the first step.

        The linearisation is applied to the velocity's increment,
        ``(xi + dt L)(V - V') = F - xi V'``: a force that changes slowly moves the cells
        at ``F/xi`` exactly (no lag, unlike ``(xi + dt L) V = F``, which slows every
        relative motion by ``1/(1 + dt k/xi)``), while a stiff relative mode is stable
        for any ``dt``: for one mode of stiffness ``k``, with ``a = dt k/xi``, the step's
        two amplification factors have sum 1 and product ``a/(1+a) < 1`` (real in
        ``(0, 1)`` for ``a <= 1/3``, complex of modulus ``sqrt(a/(1+a))`` beyond),
        against ``1 - a`` for the explicit coupling, unstable for ``a > 2``. Without
        ``v_prev`` it solves ``(xi + dt L) V = F``. ``covered``, ``origin``: as for
        :meth:`stiffness`; ``dropped``: with ``covered``, the entries that the pass which
        filled the cover left out (:attr:`dropped`)."""
        if covered:
            self.dropped = int(dropped)
        rhs = np.empty(2 * self.n)
        rhs[0::2] = fx
        rhs[1::2] = fy
        prev = None
        if v_prev is not None:
            prev = np.empty(2 * self.n)
            prev[0::2] = v_prev[0]
            prev[1::2] = v_prev[1]
            rhs -= self.xi * prev
        v = self.solve(phi, rhs, covered, origin)
        if prev is not None:
            v += prev
        return v[0::2].copy(), v[1::2].copy()

    def solve(self, phi, rhs, covered: bool = False, origin=None):
        """``(xi + dt L)^{-1} rhs``: conjugate gradients on the pair list (numba; the
        system is symmetric positive definite with condition number below
        ``1 + dt max eig(L)/xi``: a few tens of iterations), else, and when CG has not
        converged in ``CG_MAXIT`` iterations (a state far outside any healthy layer), a
        sparse direct solve."""
        if self.cnt is None:
            from scipy.sparse.linalg import spsolve

            return spsolve(self.matrix(phi), rhs)
        a, b, kxx, kxy, kyy = self.stiffness(phi, covered, origin)
        x = rhs / self.xi
        self.iterations = int(_kernels.rigid_cg(a, b, kxx, kxy, kyy, self.xi, self.dt, rhs, x,
                                                CG_TOL, CG_MAXIT))
        if self.iterations >= CG_MAXIT:
            # ill-conditioned: dt k/xi >> 1, i.e. cells overlapping far more than in any
            # healthy layer (a run diverging at a large dt); solve directly instead, and
            # let the guards judge the state
            from scipy.sparse.linalg import spsolve

            x = spsolve(self._assemble(a, b, kxx, kxy, kyy), rhs)
        return x
