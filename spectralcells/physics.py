"""The model's free energy, its derivatives and the force densities, as pure functions.

Shapes: ``phi`` is ``(cell, ny, nx)``, ``phih`` its half spectrum ``(cell, ny, nkx)``,
per-cell quantities are ``(cell,)``. Lengths and times are in simulation units.

Free energy (Zhang et al. 2020, eqs. 3-6), in the convention of the finite-difference
code the paper's simulations were run with::

    F = sum_i (gamma/lam) int [4 phi_i^2 (1-phi_i)^2 + lam^2 |grad phi_i|^2]      (CH, eq. 3)
      + sum_i mu (1 - A_i/(pi R^2))^2,   A_i = int phi_i^2                      (area, eq. 4)
      + sum_{i<j} (kappa/lam) int phi_i^2 phi_j^2                               (repulsion, eq. 5)
      + sum_{i<j} 2 omega lam int grad phi_i . grad phi_j                       (adhesion, eq. 6)

so that

    dF/dphi_i = gamma (8 phi_i (1-phi_i)(1-2 phi_i)/lam - 2 lam lap phi_i)
              - (4 mu/(pi R^2)) (1 - A_i/(pi R^2)) phi_i
              + (2 kappa/lam) phi_i sum_{j!=i} phi_j^2
              - 2 omega lam sum_{j!=i} lap phi_j .

Repulsion counts each pair once (half the paper's double sum); adhesion keeps the
paper's double sum (``2 omega lam`` per pair). Both are what the published code does.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from . import terms as _terms


# ----------------------------------------------------------------------------------------
# local (pointwise) parts of dF/dphi_i: the references of :mod:`spectralcells.terms`

def bulk_ch(phi, gamma, lam):
    """Double-well part of dF_CH/dphi: ``8 gamma/lam phi (1-phi)(1-2phi)``."""
    return _terms.CahnHilliardBulk(gamma, lam).reference(_terms.Fields(phi=phi, area=None))


def area_term(phi, area, mu, R):
    """dF_area/dphi_i: ``-(4 mu/(pi R^2)) (1 - A_i/(pi R^2)) phi_i``; ``area`` is ``(cell,)``."""
    return _terms.Area(mu, R).reference(_terms.Fields(phi=phi, area=area))


def repulsion_term(phi, sum_phi2, kappa, lam):
    """dF_rep/dphi_i: ``(2 kappa/lam) phi_i sum_{j!=i} phi_j^2``; ``sum_phi2`` is ``sum_j phi_j^2``."""
    return _terms.Repulsion(kappa, lam).reference(_terms.Fields(phi=phi, area=None,
                                                                Q=sum_phi2))


def areas(phi, dA):
    """``A_i = int phi_i^2`` (eq. 4), shape ``(cell,)``."""
    return np.einsum("ijk,ijk->i", phi, phi) * dA


def _model_terms(n, lam, gamma, kappa, mu, omega, R):
    """The free-energy terms of :mod:`spectralcells.terms` for ``n`` cells."""
    m = SimpleNamespace(lam=lam, gamma=gamma, kappa=kappa, mu=mu, omega=omega, zeta=0.0,
                        alpha=0.0, xi=1.0)
    return _terms.Terms(m, R, n)


# ----------------------------------------------------------------------------------------
# free energy and its full functional derivative (tests, diagnostics, local velocity)

def parseval_k2_table(grid):
    """``interleave(parseval_w k^2)`` of ``grid`` in double precision: the table by
    which the fused free-energy kernels (:func:`spectralcells.kernels.one_cell_terms`,
    ``free_energy_terms``) take ``int |grad phi|^2`` from the spectra."""
    from . import kernels

    return kernels.interleave((grid.parseval_w * grid.k2).astype(np.float64))


def one_cell_integrals(phi, phih, grid, wk2=None):
    """``(well, grad2)``: ``sum_i int 4 phi_i^2 (1-phi_i)^2`` and ``sum_i int |grad
    phi_i|^2`` of fields ``phi`` with spectra ``phih`` on ``grid`` (the box or each
    cell's window), by the fused :func:`spectralcells.kernels.one_cell_terms` when
    numba is there (``wk2``: its ``interleave(parseval_w k^2)`` when the caller keeps
    it), else NumPy."""
    from . import kernels

    if not kernels.AVAILABLE:
        grad2 = float(np.sum(grid.parseval_w * grid.k2 * (phih.real ** 2 + phih.imag ** 2)))
        return 4.0 * float(np.sum((phi * (1 - phi)) ** 2)) * grid.dA, grad2
    if wk2 is None:
        wk2 = parseval_k2_table(grid)
    well, grad2 = kernels.one_cell_terms(phi, np.ascontiguousarray(phih).view(grid.dtype), wk2)
    return well * grid.dA, grad2


def energy_integrals(phi, phih, area, grid):
    """The :class:`spectralcells.terms.Integrals` of box fields ``phi`` with spectra
    ``phih`` (gradients spectral, the Nyquist modes included), in NumPy expressions
    (the reference the fused paths are tested against)."""
    dA = grid.dA
    grad2 = float(np.sum(grid.parseval_w * grid.k2 * (phih.real ** 2 + phih.imag ** 2)))
    well = 4.0 * float(np.sum((phi * (1 - phi)) ** 2)) * dA
    pairs = gS = 0.0
    if phi.shape[0] > 1:
        s2 = np.sum(phi * phi, axis=0)
        s4 = np.sum(phi ** 4, axis=0)
        pairs = float(np.sum(s2 * s2 - s4)) * dA
        Sh = phih.sum(axis=0)
        gS = float(np.sum(grid.parseval_w * grid.k2 * (Sh.real ** 2 + Sh.imag ** 2)))
    return _terms.Integrals(well=well, grad2=grad2, area=area, pairs=pairs, grad_sum=gS)


def free_energy(phi, grid, lam, gamma, kappa, mu, omega, R):
    """Total free energy ``F`` (see module docstring) of ``(cell, ny, nx)`` fields, with
    gradients evaluated spectrally so that :func:`dF_dphi` is its exact discrete
    derivative."""
    s = energy_integrals(phi, grid.rfft2(phi), areas(phi, grid.dA), grid)
    return _model_terms(phi.shape[0], lam, gamma, kappa, mu, omega, R).free_energy(s)


def free_energy_fused(phi, phih, area, grid, terms):
    """:func:`free_energy` from fields whose spectra ``phih`` (Nyquist modes zero, as the
    solver keeps them) and areas are already known, with the layer's ``terms``
    (:class:`spectralcells.terms.Terms`), by the fused kernel
    :func:`spectralcells.kernels.free_energy_terms` (one pass over the fields, no
    field-sized temporaries); NumPy without numba."""
    from . import kernels

    if not kernels.AVAILABLE:
        return terms.free_energy(energy_integrals(phi, phih, area, grid))
    wk2 = parseval_k2_table(grid)
    a = np.ascontiguousarray(phih).view(grid.dtype)
    well, grad2, gS, rep = kernels.free_energy_terms(phi, a, wk2)
    many = phi.shape[0] > 1
    return terms.free_energy(_terms.Integrals(
        well=well * grid.dA, grad2=grad2, area=area, pairs=rep * grid.dA if many else 0.0,
        grad_sum=gS if many else 0.0))


def dF_dphi(phi, grid, lam, gamma, kappa, mu, omega, R, lap_phi=None):
    """Full ``dF/dphi_i`` of the module docstring, shape ``(cell, ny, nx)``."""
    if lap_phi is None:
        lap_phi = grid.irfft2(-grid.k2 * grid.rfft2(phi))
    f = _terms.Fields(phi=phi, area=areas(phi, grid.dA), lap=lap_phi,
                      Q=np.sum(phi * phi, axis=0)[None], LS=lap_phi.sum(axis=0)[None])
    return _model_terms(phi.shape[0], lam, gamma, kappa, mu, omega, R).reference(f, "all")


# ----------------------------------------------------------------------------------------
# shape, stress and forces

def deformation_tensor(phih, grid):
    """``D_i = -int (grad phi_i grad phi_i^T - tr/2)`` (eq. 7) from the half spectra,
    by Parseval: ``D_xx = -1/2 int (phi_x^2 - phi_y^2)``, ``D_xy = -int phi_x phi_y``.
    Returns ``(D_xx, D_xy)``, each ``(cell,)``."""
    p2 = phih.real ** 2 + phih.imag ** 2
    w = grid.parseval_w
    kx, ky = grid.kx, grid.ky
    Dxx = -0.5 * np.sum(w * (kx * kx - ky * ky) * p2, axis=(-2, -1))
    Dxy = -np.sum(w * (kx * ky) * p2, axis=(-2, -1))
    return Dxx, Dxy


def active_force_hat(phih, Dxx, Dxy, zeta, grid):
    """Spectrum of ``f = div sigma_D`` with ``sigma_D = -zeta sum_i phi_i D_i`` (eqs. 8-9).

    ``sigma`` is traceless and symmetric (``s_yy = -s_xx``), so
    ``f_x = d_x s_xx + d_y s_xy``, ``f_y = d_x s_xy - d_y s_xx``. The sum over cells is
    done on the spectra: no per-cell transform is needed (the reference of
    :class:`spectralcells.terms.ActiveStress`)."""
    s = _terms.ActiveStress(zeta)
    fx, fy = s.divergence_hat(*s.spectra(phih, Dxx, Dxy), grid)
    return fx, fy


def interaction_pressure(phi, lap_phi, kappa, lam, omega):
    """``P = sum_j phi_j dF_int/dphi_j``, ``F_int`` = repulsion + adhesion, by its
    definition from the pair terms' references (:mod:`spectralcells.terms`).
    ``lap_phi`` may be ``None`` when ``omega == 0``."""
    t = _model_terms(phi.shape[0], lam, 0.0, kappa, 0.0, omega, 1.0)
    f = _terms.Fields(phi=phi, area=None, lap=lap_phi, Q=np.sum(phi * phi, axis=0)[None],
                      LS=None if lap_phi is None else lap_phi.sum(axis=0)[None])
    return np.sum(phi * t.reference(f, "interaction"), axis=0)


def polar_unit(theta):
    """``p_i = (cos theta_i, sin theta_i)``."""
    return np.cos(theta), np.sin(theta)


# ----------------------------------------------------------------------------------------
# kinematics

def centre_of_mass(phih, grid):
    """Periodic-aware centres of mass ``(x, y)`` of ``phi_i``: the circular mean, which is
    the phase of the first Fourier mode along each axis. Shape ``(cell,)`` each, in
    ``[0, L)``."""
    cx = (-np.angle(phih[:, 0, 1]) / (2 * np.pi) * grid.Lx) % grid.Lx
    cy = (-np.angle(phih[:, 1, 0]) / (2 * np.pi) * grid.Ly) % grid.Ly
    return cx, cy


def centre_of_mass_velocity(phih, rate_h, grid):
    """Rate of change of :func:`centre_of_mass` given ``d phih/dt``: ``-d arg(c)/dt / k``
    with ``d arg(c)/dt = Im(c'/c)``."""
    vx = -np.imag(rate_h[:, 0, 1] / phih[:, 0, 1]) * grid.Lx / (2 * np.pi)
    vy = -np.imag(rate_h[:, 1, 0] / phih[:, 1, 0]) * grid.Ly / (2 * np.pi)
    return vx, vy


def minimum_image(d, L):
    """Displacement ``d`` folded into ``[-L/2, L/2)``."""
    return (d + 0.5 * L) % L - 0.5 * L
