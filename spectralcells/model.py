"""The semi-discrete equations of motion, split for IMEX time stepping.

``d phih_i/dt = L phih + N(phih, theta)`` in Fourier space, where the implicit part

    -L phih_i = 2 lam k^2 [(gamma - omega) phih_i + omega sum_j phih_j]

holds the stiff ``2 gamma lam k^2`` Cahn-Hilliard term and, when
``numerics.adhesion = "implicit"``, the adhesion coupling
``+2 omega lam sum_{j!=i} lap phi_j`` (rank one across cells, so its solve is two
divisions per wavenumber). Everything else is explicit: the double well, area and
repulsion terms, and advection (unless cells move by exact translation,
:meth:`CellLayer.carry`).

Terms whose coefficients are zero are skipped, and a one-cell scene computes no
interactions.

Two implementations of :meth:`CellLayer.explicit` give the same numbers to round-off
(``tests/test_kernels.py``): the NumPy expressions of :mod:`spectralcells.physics`
(the reference, and the only one for ``velocity = "local"``), and, for the cell
formulation when numba is installed, the fused kernels of :mod:`spectralcells.kernels`
with buffers and FFTW plans allocated once, which cost little more than the step's
three batched transforms. ``SPECTRALCELLS_KERNELS=numpy`` (or ``kernels="numpy"``)
forces the reference.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import pyfftw

from . import kernels as _kernels, physics
from .coupling import COUPLINGS, THRESHOLD, RigidCoupling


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
    for passive relaxation), ``advect``: ``"translate"`` (cells move by an exact
    translation of their spectra over each step, :meth:`carry`; no advection term in
    the rates), ``"explicit"`` or ``"none"``. ``box``: the periodic box the
    cells live in, when ``grid`` is not it (per-cell windows, :mod:`spectralcells.windows`);
    the velocity coupling's point cover is of its points.
    """

    def __init__(self, model, grid, n_cells: int, R: float, adhesion: str = "implicit",
                 advect: str = "explicit", kernels: str | None = None,
                 coupling: str = "explicit", dt: float | None = None, box=None,
                 reuse_rate: bool = False):
        self.m = model
        self.grid = grid
        self.box = box if box is not None else grid
        self.n = int(n_cells)
        self.R = float(R)
        if advect not in ("translate", "explicit", "none"):
            raise ValueError(f"advect={advect!r}: use translate, explicit or none")
        if advect == "translate" and model.velocity != "cell":
            raise ValueError("advect='translate' needs model.velocity = 'cell'")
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
        backend = kernels or os.environ.get("SPECTRALCELLS_KERNELS", "auto")
        if backend not in ("auto", "numba", "numpy"):
            raise ValueError(f"kernels={backend!r}: use auto, numba or numpy")
        if backend == "numba" and not _kernels.AVAILABLE:
            raise ValueError("kernels='numba' needs numba: pip install spectralcells[fast]")
        # arrays, transforms, fused kernels and the step's operations
        # (spectralcells.backend): the numba backend's explicit pass is the fused one
        self.ops = grid.backend("numba" if backend != "numpy" and _kernels.AVAILABLE
                                else "numpy")
        self.fused = self.ops.kernels is not None
        # cells on windows of their own (spectralcells.windows) rather than on the box
        self.windowed = False
        self.stab = 0.0
        if coupling not in COUPLINGS:
            raise ValueError(f"coupling={coupling!r}: use explicit or implicit")
        # the implicit rigid-body coupling (spectralcells.coupling) needs the step and
        # something stiff to treat: overlapping cells that repel
        self.coupling = None
        if coupling == "implicit" and self.velocity == "cell" and self.has_repulsion:
            if dt is None:
                raise ValueError("coupling='implicit' needs the time step dt")
            b = self.box
            self.coupling = RigidCoupling(self.n, model.kappa, model.lam, model.xi, b.dA,
                                          (b.h, b.h), dt, shape=b.shape)
        self._buf = None
        # no step keeps an explicit rate past the next evaluation (one-step schemes):
        # the fused path then writes every rate into the same buffer
        self.reuse_rate = bool(reuse_rate)
        # seconds per phase of the fused path, accumulated when set to a dict
        # (``spectralcells bench``): spectra, transforms, pressure, scalar, local, fourier
        self.timings: dict | None = None

    def _tick(self, key, t0):
        t = time.perf_counter()
        if self.timings is not None:
            self.timings[key] = self.timings.get(key, 0.0) + (t - t0)
        return t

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

    @property
    def rank_one(self) -> bool:
        """Whether the implicit operator couples the cells (its solve needs ``sum_i``)."""
        return self.lin_rank1 is not None

    def solve_level(self, a0: float, c0dt: float, rhs, total=None):
        """The new level of a step: :meth:`solve` on the layer's backend, Nyquist modes
        zeroed; may overwrite ``rhs``. ``total``: ``sum_i rhs_i`` when the caller
        already has it."""
        d = a0 + c0dt * self.lin_diag
        e = c0dt * self.lin_rank1 if self.lin_rank1 is not None else None
        return self.ops.solve(rhs, d, e, total)

    # ---- advection by translation ---------------------------------------------------
    def displacement(self, levels, order: int, dt: float, ratio: float = 1.0):
        """``(dx, dy)``, each ``(cell,)``: how far each cell moves over a step of
        ``dt`` from level ``levels[0]``: ``dt V^n`` at first order; at second order the
        velocity extrapolated to the step's midpoint, ``dt ((1 + w/2) V^n - w/2
        V^{n-1})``, ``w = ratio`` the new step over the one between the two levels."""
        lv = levels[0]
        if order >= 2 and len(levels) > 1 and levels[1].vx is not None:
            p, w = levels[1], float(ratio)
            return (dt * ((1 + w / 2) * lv.vx - w / 2 * p.vx),
                    dt * ((1 + w / 2) * lv.vy - w / 2 * p.vy))
        return dt * lv.vx, dt * lv.vy

    def carry(self, levels, keep: int, order: int, dt: float, ratio: float = 1.0):
        """The translation hook of the step: with ``advect = "translate"``, carries the
        first ``keep`` of ``levels`` (the ones the history keeps; their spectra and
        rates are replaced by new arrays) into the frame of the new level, moved by
        :meth:`displacement`, and returns the shift (of :attr:`ops`) that carries the
        others in the rhs; ``None``, and nothing moved, without translation."""
        if self.advect != "translate":
            return None
        shift = self.ops.shift(*self.displacement(levels, order, dt, ratio))
        for lev in levels[:keep]:
            lev.uh = self.ops.translate(lev.uh, shift)
            lev.Nh = self.ops.translate(lev.Nh, shift)
        return shift

    # ---- explicit part ------------------------------------------------------------------
    def explicit(self, phih, theta, v_prev=None, origin=None) -> Rates:
        """The explicit rates at one time level (see :class:`Rates`). ``v_prev``: the
        previous step's cell velocities ``(2, cell)``, used by the implicit coupling;
        ``origin``: where each cell's grid sits on the box (``None`` on the box itself;
        per-cell windows, :class:`spectralcells.windows.WindowLayer`)."""
        if self.fused:
            if self.velocity == "local":
                return self._explicit_fused_local(phih, theta)
            return self._explicit_fused(phih, theta, v_prev)
        return self._explicit_numpy(phih, theta, v_prev)

    def _buffers(self):
        """Transform plans and work arrays of the fused path, built on first use."""
        if self._buf is None:
            g, n = self.grid, self.n
            plan = self.ops.plan
            b = {"inv_phi": plan(n, inverse=True)}
            if self.velocity == "local":
                # dF/dphi_i needs lap phi_i, the pointwise velocity grad phi_i
                b["inv_gx"] = plan(n, inverse=True)
                b["inv_gy"] = plan(n, inverse=True)
            if self.has_adhesion or self.velocity == "local":
                # lap phi is dead once the pressure is summed: the local rate reuses it
                b["inv_lap"] = plan(n, inverse=True)
                b["fwd"] = plan(n, inverse=False, real=b["inv_lap"].output_array)
            else:
                b["fwd"] = plan(n, inverse=False)
            w = g.parseval_w
            scale = 1.0 / (g.nx * g.ny)
            b["w"] = _kernels.interleave(np.broadcast_to(w, g.fshape))
            b["wxx"] = _kernels.interleave(w * (g.kx * g.kx - g.ky * g.ky))
            b["wxy"] = _kernels.interleave(w * (g.kx * g.ky))
            b["k2s"] = _kernels.interleave(-scale * g.k2)
            b["scale"] = g.dtype.type(scale)
            b["zeros"] = np.zeros(g.shape, g.dtype)
            b["ikx"] = np.ascontiguousarray(g.ikx[0])
            b["iky"] = np.ascontiguousarray(g.iky[:, 0])
            b["sxx"] = np.zeros(g.fshape, g.cdtype)
            b["sxy"] = np.zeros(g.fshape, g.cdtype)
            b["P"] = np.zeros(g.shape, g.dtype)
            b["dummy3"] = np.zeros((1, 1, 1), g.cdtype)
            b["dummy2"] = np.zeros((1, 1), g.dtype)
            if self.velocity == "local":
                # i k / (nx ny): the inverse transforms' normalisation folded in
                b["ikx_s"] = (g.ikx[0] * scale).astype(g.cdtype)
                b["iky_s"] = (g.iky[:, 0] * scale).astype(g.cdtype)[:, None]
            self._buf = b
        return self._buf

    def _explicit_fused(self, phih, theta, v_prev=None) -> Rates:
        """:meth:`_explicit_numpy` for the cell formulation, fused (see module doc).

        Passes over the cell fields: one over the spectra (inverse-transform inputs,
        areas, deformation tensors, active stress), the inverse transforms of ``phi``
        (and ``lap phi`` with adhesion), one over ``phi`` (and ``lap phi``) for the
        pressure, one over ``phi`` for the local rate and the cell forces, the forward
        transform. Scalar fields (``P``, ``grad P``, ``div sigma_D``) cost 1/N of that."""
        m, g, n = self.m, self.grid, self.n
        b = self._buffers()
        fwd = b["fwd"]
        phi, lap, area, Dxx, Dxy, t = self._fields(phih, b, float(m.zeta),
                                                   self.has_active_stress)

        Q = None
        Gh = None
        if self.has_repulsion or self.has_adhesion:
            Q = _kernels.interaction_pressure(phi, lap if lap is not None else phi,
                                              float(m.kappa if self.has_repulsion else 0.0),
                                              float(m.lam),
                                              float(m.omega if self.has_adhesion else 0.0), b["P"])
            t = self._tick("pressure", t)
            Ph = g.rfft2(b["P"])
            Gh = np.stack([-g.ikx[0] * Ph, -g.iky[:, 0, None] * Ph])
        if self.has_active_stress:
            fh = self._stress_divergence_hat(b["sxx"], b["sxy"])
            Gh = fh if Gh is None else Gh + fh
        coupled = Gh is not None
        G = g.irfft2(Gh) if coupled else (b["zeros"], b["zeros"])
        t = self._tick("scalar", t)
        fx = np.zeros(n)
        fy = np.zeros(n)
        # without repulsion Q is zeros and its coefficient zero
        cover = self._cover_args(coupled)
        dropped = _kernels.local_rate(phi, area, Q if self.has_repulsion else b["zeros"],
                                      G[0], G[1], coupled, float(m.gamma), float(m.lam),
                                      float(m.mu),
                                      float(m.kappa) if self.has_repulsion else 0.0, self.R,
                                      g.dA, fwd.input_array, fx, fy, *cover)
        t = self._tick("local", t)
        Nh = self._forward(b, fwd)
        t = self._tick("forward", t)

        vx = vy = None
        if self.velocity == "cell":
            if self.has_polar:
                px, py = physics.polar_unit(theta)
                fx += m.alpha * px
                fy += m.alpha * py
            if self.coupling is not None:
                if cover[0]:
                    self.coupling.dropped = int(dropped)
                vx, vy = self.coupling.velocities(phi, fx, fy, v_prev, covered=cover[0])
                t = self._tick("coupling", t)
            else:
                vx, vy = fx / m.xi, fy / m.xi
        self._fourier_terms(Nh, phih, vx, vy, b)
        self._tick("fourier", t)
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vx, vcy=vy, vx=vx, vy=vy)

    def _fields(self, phih, b, zeta, want_stress):
        """The spectra pass and the inverse transforms of the fused path: ``(phi, lap,
        area, Dxx, Dxy, t)`` with ``lap`` ``None`` without adhesion, ``t`` the clock after
        them; with ``want_stress`` the active-stress spectra go to ``b["sxx"], b["sxy"]``."""
        n, rv = self.n, self.grid.dtype   # complex arrays enter as interleaved real views
        inv_phi, inv_lap = b["inv_phi"], b.get("inv_lap")
        area, Dxx, Dxy = np.empty(n), np.empty(n), np.empty(n)
        t = time.perf_counter()
        _kernels.prepare_spectra(
            phih.view(rv), b["scale"], b["k2s"], b["wxx"], b["wxy"], b["w"],
            inv_phi.input_array.view(rv),
            (inv_lap.input_array if inv_lap is not None else b["dummy3"]).view(rv),
            inv_lap is not None, Dxx, Dxy, area, b["sxx"].view(rv), b["sxy"].view(rv),
            zeta, want_stress)
        t = self._tick("spectra", t)
        inv_phi.execute()
        lap = None
        if inv_lap is not None:
            inv_lap.execute()
            lap = inv_lap.output_array
        t = self._tick("transforms", t)
        return inv_phi.output_array, lap, area, Dxx, Dxy, t

    def _forward(self, b, fwd):
        """The forward transform of the rate in ``fwd.input_array``, into a new array or,
        with :attr:`reuse_rate`, into one buffer kept for every step."""
        if self.reuse_rate:
            # nothing keeps the rate past its step: one buffer for all of them
            if "Nh" not in b:
                b["Nh"] = pyfftw.empty_aligned(fwd.output_array.shape, fwd.output_array.dtype)
            Nh = b["Nh"]
        else:   # a multistep history keeps it
            Nh = pyfftw.empty_aligned(fwd.output_array.shape, fwd.output_array.dtype)
        fwd.update_arrays(fwd.input_array, Nh)
        fwd.execute()
        return Nh

    def _cover_args(self, coupled):
        """``local_rate``'s last arguments: fill the coupling's point cover in its pass."""
        c = self.coupling
        if c is not None and coupled and c.cnt is not None:
            return True, THRESHOLD, c.cnt, c.occ
        b = self._buffers()
        if "nocover" not in b:
            b["nocover"] = (False, 0.0, np.zeros((1, 1), np.int32),
                            np.zeros((1, 1, 1), np.int32))
        return b["nocover"]

    def _fourier_terms(self, Nh, phih, vx, vy, b):
        """Explicit terms added to ``Nh`` in Fourier space (fused path)."""
        m, g = self.m, self.grid
        if self.has_adhesion and not self.implicit_adhesion:
            Sh = phih.sum(axis=0)
            Nh -= 2.0 * m.omega * m.lam * g.k2 * (Sh - phih)
        if self.advect == "explicit" and vx is not None:
            _kernels.advect_explicit(Nh, phih, b["ikx"], b["iky"], vx, vy)

    # ---- the pointwise formulation (model.velocity = "local"), fused ---------------------
    def _frames(self):
        """``(oy, ox, order)``: where each cell's grid sits on the box and the order the
        passes visit the cells in (the box: origins 0, cells in index order)."""
        if "frames" not in self._buf:
            z = np.zeros(self.n, np.int64)
            self._buf["frames"] = (z, z, np.arange(self.n, dtype=np.int64))
        return self._buf["frames"]

    def _box_buffers(self):
        """The box fields of the sums over cells and of the active force."""
        if "box" not in self._buf:
            shape, dt = self.box.shape, self.box.dtype
            self._buf["box"] = {k: np.zeros(shape, dt)
                                for k in ("Q", "Q4", "S", "LS", "T", "SXX", "SXY")}
        return self._buf["box"]

    def _stress_divergence_hat(self, sxx, sxy):
        """The spectrum of ``div sigma_D`` (eq. 8's force density, ``(2, ny, nkx)``) from
        the spectra of the traceless stress's ``xx`` and ``xy`` components on the box."""
        g = self.box
        return np.stack([g.ikx[0] * sxx + g.iky * sxy, g.ikx[0] * sxy - g.iky * sxx])

    def _forces_field(self, P, SXX, SXY):
        """``G = div sigma_D - grad P`` on the box from box fields (``sigma_D = -zeta
        (SXX, SXY)``, eq. 8); ``None`` when there is neither."""
        g = self.box
        Gh = None
        if P is not None:
            Ph = g.rfft2(P)
            Gh = np.stack([-g.ikx[0] * Ph, -g.iky[:, 0, None] * Ph])
        if SXX is not None:
            sh = g.rfft2(np.stack([SXX, SXY])) * (-self.m.zeta)
            fh = self._stress_divergence_hat(sh[0], sh[1])
            Gh = fh if Gh is None else Gh + fh
        return None if Gh is None else g.irfft2(Gh)

    def _explicit_fused_local(self, phih, theta) -> Rates:
        """The pointwise formulation (eq. 2 read literally) on the fused kernels, on the
        box or on windows: the spectra pass, four inverse transforms (``phi``, ``lap
        phi``, ``grad phi``), one scatter of the sums over cells onto the box (``sum
        phi^2`` for repulsion, ``sum lap phi`` for adhesion's part of ``dF/dphi``, the
        active stress on windows), ``div sigma_D`` on the box, one pass
        (:func:`kernels.local_rate_pointwise`) for the rate, the forward transform. The
        centre-of-mass velocity is the rate of change of the circular-mean centre (two
        Fourier modes per cell)."""
        m, g, n = self.m, self.grid, self.n
        b = self._buffers()
        fwd = b["fwd"]
        stress = self.has_active_stress
        # the box has the active stress from the spectra pass; windows sum it on the box
        phi, lap, area, Dxx, Dxy, t = self._fields(phih, b, float(m.zeta),
                                                   stress and not self.windowed)
        gx_plan, gy_plan = b["inv_gx"], b["inv_gy"]
        np.multiply(phih, b["ikx_s"], out=gx_plan.input_array)
        np.multiply(phih, b["iky_s"], out=gy_plan.input_array)
        gx_plan.execute()
        gy_plan.execute()
        t = self._tick("transforms", t)
        oy, ox, order = self._frames()
        box = self._box_buffers()
        rep, adh = self.has_repulsion, self.has_adhesion
        sum_stress = stress and self.windowed
        if rep or adh or sum_stress:
            _kernels.window_sums(phi, lap, oy, ox, order, Dxx, Dxy, adh, sum_stress,
                                 box["Q"], box["Q4"], box["S"], box["LS"], box["T"],
                                 box["SXX"], box["SXY"])
        t = self._tick("pressure", t)
        F = (box["SXX"], box["SXY"])     # unread without active stress
        if sum_stress:
            F = self._forces_field(None, box["SXX"], box["SXY"])
        elif stress:
            F = g.irfft2(self._stress_divergence_hat(b["sxx"], b["sxy"]))
        t = self._tick("scalar", t)
        px, py = physics.polar_unit(theta) if self.has_polar else (area, area)
        _kernels.local_rate_pointwise(
            phi, lap, gx_plan.output_array, gy_plan.output_array, oy, ox, order, area,
            box["Q"], box["LS"], F[0], F[1], px, py, rep, adh, adh and self.windowed, stress,
            self.has_polar, float(m.gamma), float(m.lam), float(m.mu), float(m.kappa),
            float(m.omega), float(self.stab), float(m.alpha), float(m.xi), self.R,
            fwd.input_array)
        t = self._tick("local", t)
        Nh = self._forward(b, fwd)
        t = self._tick("forward", t)
        self._fourier_terms(Nh, phih, None, None, b)
        vcx, vcy = self._com_velocity(phih, Nh)
        self._tick("fourier", t)
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vcx, vcy=vcy)

    def _com_velocity(self, phih, Nh):
        """:func:`physics.centre_of_mass_velocity` from the two Fourier modes it reads
        of ``d phih/dt = Nh + L phih``."""
        rows, cols = (0, 1), (1, 0)      # the modes (0, 1) and (1, 0), (cell, 2) each
        p1 = phih[:, rows, cols]
        rate = Nh[:, rows, cols] - self.lin_diag[rows, cols] * p1
        if self.lin_rank1 is not None:
            rate -= self.lin_rank1[rows, cols] * p1.sum(axis=0)
        ph = np.zeros((self.n, 2, 2), phih.dtype)
        rh = np.zeros((self.n, 2, 2), phih.dtype)
        ph[:, rows, cols] = p1
        rh[:, rows, cols] = rate
        return physics.centre_of_mass_velocity(ph, rh, self.grid)

    def _explicit_numpy(self, phih, theta, v_prev=None) -> Rates:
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
            vx, vy = self._cell_velocity(phi, lap_phi, sum_phi2, fh, px, py, v_prev)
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

    def _cell_velocity(self, phi, lap_phi, sum_phi2, fh, px, py, v_prev=None):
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
        if self.coupling is not None:
            return self.coupling.velocities(phi, fx, fy, v_prev)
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
        f = g.irfft2(np.stack(fh)) if fh is not None else None
        return physics.pointwise_advection(dF, gx, gy, phi, px, py, m.alpha, f, m.xi)
