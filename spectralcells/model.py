"""The semi-discrete equations of motion, split for IMEX time stepping.

``d phih_i/dt = L phih + N(phih, theta)`` in Fourier space, where the implicit part

    -L phih_i = 2 lam k^2 [(gamma - omega) phih_i + omega sum_j phih_j]

holds the stiff ``2 gamma lam k^2`` Cahn-Hilliard term and, when
``numerics.adhesion = "implicit"``, the adhesion coupling
``+2 omega lam sum_{j!=i} lap phi_j`` (rank one across cells, so its solve is two
divisions per wavenumber). Everything else is explicit: the double well, area and
repulsion terms, and advection (unless the integrator translates cells exactly).

Terms whose coefficients are zero are skipped, and a one-cell scene computes no
interactions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import physics


@dataclass
class Rates:
    """Everything evaluated from the state at one time level.

    ``Nh``: explicit right-hand side (Fourier, ``(cell, ny, nkx)``); ``vx, vy``: cell
    velocities used for advection in the cell formulation (``None`` in ``local``);
    ``vcx, vcy``: centre-of-mass velocities (polarity, output); ``phi``: real fields
    (a buffer reused at the next evaluation: copy before keeping).
    """

    Nh: np.ndarray
    phi: np.ndarray
    area: np.ndarray
    Dxx: np.ndarray
    Dxy: np.ndarray
    vcx: np.ndarray
    vcy: np.ndarray
    vx: np.ndarray | None = None
    vy: np.ndarray | None = None


class CellLayer:
    """The right-hand side of the multi-phase-field model for one scene.

    ``model`` is a :class:`spectralcells.scene.Model` (possibly with ``alpha = zeta = 0``
    for passive relaxation), ``advect``: ``"translate"`` (the integrator moves cells; no
    advection term here), ``"explicit"`` or ``"none"``.
    """

    def __init__(self, model, grid, n_cells: int, R: float, adhesion: str = "implicit",
                 advect: str = "explicit"):
        self.m = model
        self.grid = grid
        self.n = int(n_cells)
        self.R = float(R)
        self.advect = advect
        self.velocity = model.velocity
        self.interacting = self.n > 1
        self.has_adhesion = self.interacting and model.omega != 0.0
        self.implicit_adhesion = self.has_adhesion and adhesion == "implicit"
        self.has_repulsion = self.interacting and model.kappa != 0.0
        self.has_active_stress = model.zeta != 0.0
        self.has_polar = model.alpha != 0.0
        w_imp = model.omega if self.implicit_adhesion else 0.0
        two_lam_k2 = 2.0 * model.lam * grid.k2
        self.lin_diag = two_lam_k2 * (model.gamma - w_imp)   # (ny, nkx)
        self.lin_rank1 = two_lam_k2 * w_imp if w_imp else None

    # ---- implicit part ------------------------------------------------------------------
    def apply_L(self, uh):
        out = -self.lin_diag * uh
        if self.lin_rank1 is not None:
            out -= self.lin_rank1 * uh.sum(axis=0)
        return out

    def solve(self, a0: float, c0dt: float, rhs):
        """``x`` with ``(a0 - c0dt L) x = rhs``; rank-one Sherman-Morrison across cells."""
        d = a0 + c0dt * self.lin_diag
        if self.lin_rank1 is None:
            return rhs / d
        e = c0dt * self.lin_rank1
        total = rhs.sum(axis=0) / (d + self.n * e)
        return (rhs - e * total) / d

    # ---- explicit part ------------------------------------------------------------------
    def explicit(self, phih, theta) -> Rates:
        m, g = self.m, self.grid
        phi = g.irfft2(phih)
        area = physics.areas(phi, g.dA)
        # Cheap (Parseval on the spectra) and always written out, so always computed.
        Dxx, Dxy = physics.deformation_tensor(phih, g)
        local = physics.bulk_ch(phi, m.gamma, m.lam)
        local += physics.area_term(phi, area, m.mu, self.R)
        sum_phi2 = None
        if self.has_repulsion:
            sum_phi2 = np.einsum("ijk,ijk->jk", phi, phi)
            local += physics.repulsion_term(phi, sum_phi2, m.kappa, m.lam)
        # ``local`` now holds the explicit pointwise part of dF/dphi; the rate is minus it.
        lap_phi = g.irfft2(-g.k2 * phih) if self.has_adhesion else None

        fh = physics.active_force_hat(phih, Dxx, Dxy, m.zeta, g) if self.has_active_stress else None
        px, py = physics.polar_unit(theta) if self.has_polar else (None, None)

        vx = vy = None
        fourier_extra = None
        if self.velocity == "cell":
            vx, vy = self._cell_velocity(phi, lap_phi, sum_phi2, fh, px, py)
            rate_real = -local
            if self.advect == "explicit":
                fourier_extra = -(g.ikx * vx[:, None, None] + g.iky * vy[:, None, None]) * phih
        else:
            rate_real = -local
            if self.advect != "none":
                rate_real = rate_real - self._local_advection(phi, phih, local, lap_phi, fh, px, py)

        Nh = g.rfft2(rate_real)
        if self.has_adhesion and not self.implicit_adhesion:
            Sh = phih.sum(axis=0)
            Nh -= 2.0 * m.omega * m.lam * g.k2 * (Sh - phih)
        if fourier_extra is not None:
            Nh += fourier_extra

        if self.velocity == "cell":
            vcx, vcy = vx, vy
        else:
            rate_h = Nh + self.apply_L(phih)
            vcx, vcy = physics.centre_of_mass_velocity(phih, rate_h, g)
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vcx, vcy=vcy, vx=vx, vy=vy)

    def _cell_velocity(self, phi, lap_phi, sum_phi2, fh, px, py):
        """``xi V_i = int P grad phi_i + int phi_i div sigma_D + alpha p_i``.

        ``int P grad phi_i = -int phi_i grad P`` (periodic box), so one gradient of the
        scalar ``P`` replaces a gradient of every cell."""
        m, g = self.m, self.grid
        fx = np.zeros(self.n)
        fy = np.zeros(self.n)
        if self.has_repulsion or self.has_adhesion:
            sum_phi = phi.sum(axis=0) if self.has_adhesion else None
            s2 = sum_phi2 if sum_phi2 is not None else np.einsum("ijk,ijk->jk", phi, phi)
            kappa = m.kappa if self.has_repulsion else 0.0
            P = physics.interaction_pressure(phi, lap_phi, sum_phi, s2, kappa, m.lam,
                                             m.omega if self.has_adhesion else 0.0)
            Ph = g.rfft2(P)
            dP = g.irfft2(np.stack([g.ikx[0] * Ph, g.iky * Ph]))
            fx -= np.einsum("ijk,jk->i", phi, dP[0]) * g.dA
            fy -= np.einsum("ijk,jk->i", phi, dP[1]) * g.dA
        if fh is not None:
            f = g.irfft2(np.stack(fh))
            fx += np.einsum("ijk,jk->i", phi, f[0]) * g.dA
            fy += np.einsum("ijk,jk->i", phi, f[1]) * g.dA
        if px is not None:
            fx += m.alpha * px
            fy += m.alpha * py
        return fx / m.xi, fy / m.xi

    def _local_advection(self, phi, phih, local, lap_phi, fh, px, py):
        """``v_i(x) . grad phi_i`` with ``xi v_i = dF/dphi_i grad phi_i + alpha phi_i p_i
        + div sigma_D`` (eq. 2 read literally)."""
        m, g = self.m, self.grid
        grads = g.irfft2(np.concatenate([g.ikx * phih, g.iky * phih]))
        gx, gy = grads[: self.n], grads[self.n:]
        lap = lap_phi if lap_phi is not None else g.irfft2(-g.k2 * phih)
        dF = local - 2.0 * m.gamma * m.lam * lap
        if self.has_adhesion:
            dF -= 2.0 * m.omega * m.lam * (lap.sum(axis=0) - lap)
        vx = dF * gx
        vy = dF * gy
        if px is not None:
            vx += m.alpha * px[:, None, None] * phi
            vy += m.alpha * py[:, None, None] * phi
        if fh is not None:
            f = g.irfft2(np.stack(fh))
            vx += f[0]
            vy += f[1]
        return (vx * gx + vy * gy) / m.xi
