"""The semi-discrete equations of motion, split for IMEX time stepping.

``d phih_i/dt = L phih + N(phih, theta)`` in Fourier space, where the implicit part

    -L phih_i = k^2 (d phih_i + r sum_j phih_j)

is the sum of the implicit terms' multipliers (:mod:`spectralcells.terms`): the stiff
Cahn-Hilliard gradient term ``d = 2 gamma lam`` and, when ``numerics.adhesion =
"implicit"`` on the box, the adhesion coupling (``d -= 2 omega lam``, ``r = 2 omega
lam``: rank one across cells, so its solve is two divisions per wavenumber).
Everything else is explicit: the double well, area and repulsion terms (and adhesion on
windows), the forces, and advection (unless cells move by exact translation,
:meth:`CellLayer.translation`).

Terms whose coefficients are zero are skipped, and a one-cell scene computes no
interactions.

Two implementations of :meth:`CellLayer.explicit` give the same numbers to round-off
(``tests/test_kernels.py``, ``tests/test_windows.py``): the terms' NumPy references
(:meth:`spectralcells.terms.Terms.reference`), and, when numba is installed, the fused
kernels of :mod:`spectralcells.kernels`, which take the terms' pointwise coefficients,
with buffers and FFTW plans allocated once; they cost little more than the step's
batched transforms. Both run on either geometry (:mod:`spectralcells.geometry`: the
whole box, or per-cell windows). ``SPECTRALCELLS_KERNELS=numpy`` (or
``kernels="numpy"``) forces the reference.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np
import pyfftw

from . import kernels as _kernels, physics, terms as _terms
from .coupling import COUPLINGS, THRESHOLD, RigidCoupling
from .geometry import BoxGeometry
from .grid import BoxTransforms


@dataclass
class Rates:
    """Everything evaluated from the state at one time level.

    ``Nh``: explicit right-hand side (Fourier, ``(cell, ny, nkx)``); ``vx, vy``: cell
    velocities used for advection in the cell formulation (``None`` in ``local``);
    ``vcx, vcy``: centre-of-mass velocities (polarity, output); ``phi``: real fields
    (a buffer reused at the next evaluation: copy before keeping); ``speed``: in the
    local formulation, the largest pointwise speed ``|v_i(x)|`` on the cells' supports
    (``phi_i > kernels.SUPPORT``), whose ``dt`` times is the step's largest displacement
    (:attr:`spectralcells.scene.Time.max_displacement`); ``None`` for rigid cells.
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
    speed: float | None = None


class CellLayer:
    """The right-hand side of the multi-phase-field model for one scene.

    ``model`` is a :class:`spectralcells.scene.Model` (possibly with ``alpha = zeta = 0``
    for passive relaxation), ``advect``: ``"translate"`` (cells move by an exact
    translation of their spectra over each step, :meth:`translation`; no advection term in
    the rates), ``"explicit"`` or ``"none"``. ``grid`` is the grid of each cell's field;
    ``geometry`` where those fields sit on the box (:mod:`spectralcells.geometry`;
    default: the whole box ``grid``, per-cell windows in
    :class:`spectralcells.windows.WindowLayer`); the velocity coupling's point cover is
    of the box's points. ``adhesion``: ``numerics.adhesion``, as far as the geometry
    can take it (:meth:`spectralcells.geometry.BoxGeometry.adhesion`: implicit by the
    rank-one solve on the box; explicit with the stabiliser on windows).
    ``extra_terms``: further free-energy terms (:mod:`spectralcells.terms`).
    """

    def __init__(self, model, grid, n_cells: int, R: float, adhesion: str = "implicit",
                 advect: str = "explicit", kernels: str | None = None,
                 coupling: str = "explicit", dt: float | None = None, geometry=None,
                 reuse_rate: bool = False, extra_terms=()):
        self.m = model
        self.grid = grid
        self.n = int(n_cells)
        self.geometry = geometry if geometry is not None else BoxGeometry(grid, self.n)
        self.box = self.geometry.grid
        self.R = float(R)
        if advect not in ("translate", "explicit", "none"):
            raise ValueError(f"advect={advect!r}: use translate, explicit or none")
        if advect == "translate" and model.velocity != "cell":
            raise ValueError("advect='translate' needs model.velocity = 'cell'")
        self.advect = advect
        self.velocity = model.velocity
        # the geometry says where adhesion goes: into the rank-one solve, or explicit (in
        # Fourier space on the box, with a stabiliser on windows)
        adh = self.geometry.adhesion(model, self.n, adhesion)
        self.terms = _terms.Terms(model, R, self.n, implicit=adh.implicit, fourier=adh.fourier,
                                  stabiliser=adh.stabiliser, extra=extra_terms)
        T = self.terms
        self.interacting = T.interacting
        self.has_adhesion = T.has("adhesion")
        # the active stress from the spectra pass when every cell is on the box's
        # wavenumbers, else summed on the box from the cells' fields
        self.stress_from_spectra = T.stress is not None and self.geometry.one_frame
        self.has_repulsion = T.has("repulsion")
        self.has_active_stress = T.stress is not None
        self.has_polar = T.polar is not None
        d, r = T.implicit_multipliers()
        self.lin_diag = d * grid.k2   # (ny, nkx)
        self.lin_rank1 = r * grid.k2 if r else None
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
        # lap phi_i: for the pressure and explicit adhesion, the pointwise velocity, or
        # a term that reads it
        self.needs_lap = (self.has_adhesion or self.velocity == "local"
                          or "lap" in T.needs("explicit"))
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
                                          (b.h, b.h), dt, shape=b.shape,
                                          kernels=self.ops.kernels)
        self._buf = None
        # no step keeps an explicit rate past the next evaluation (one-step schemes):
        # the fused path then writes every rate into the same buffer
        self.reuse_rate = bool(reuse_rate)
        self._timings: dict | None = None   # :meth:`time_phases`

    @property
    def stab(self) -> float:
        """The stabiliser's diffusivity ``s`` (0 on the box)."""
        return self.terms.stabiliser

    def time_phases(self, into: dict | None) -> None:
        """Accumulate the seconds of each phase of the fused path (spectra, transforms,
        pressure, scalar, local, forward, coupling, fourier) into the dict ``into`` from
        now on (``spectralcells bench``); ``None`` stops."""
        self._timings = into

    def _real(self, *values):
        """Coefficients (scalars, per-cell arrays) in the grid's precision for the fused
        kernels: a double-precision coefficient promotes a single-precision kernel's
        arithmetic to double, with two conversions per point, which made float32 slower
        than float64 in the passes over the windows. A no-op in double precision."""
        rt = self.grid.dtype.type
        if rt is np.float64:
            return values
        return tuple(v.astype(rt) if isinstance(v, np.ndarray) else rt(v) for v in values)

    def _tick(self, key, t0):
        t = time.perf_counter()
        if self._timings is not None:
            self._timings[key] = self._timings.get(key, 0.0) + (t - t0)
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

    def implicit_operator(self, a0: float, c0dt: float):
        """``(d, e)``: the step's implicit operator ``a0 - c0dt L`` as ``d + e 1 1^T``
        per wavenumber, ``e`` ``None`` without the rank-one coupling (the backend's
        ``solve`` and ``combine(..., diagonal=d)``; :meth:`solve` is the reference)."""
        d = a0 + c0dt * self.lin_diag
        e = c0dt * self.lin_rank1 if self.lin_rank1 is not None else None
        return d, e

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

    def translation(self, levels, order: int, dt: float, ratio: float = 1.0):
        """The translation hook of the step: with ``advect = "translate"``, the shift
        (of :attr:`ops`) that carries the stored levels into the frame of the new
        level, moved by :meth:`displacement`; ``None`` without translation. The
        integrator applies it to the terms of the rhs and to the levels it keeps, in
        the same pass (:meth:`spectralcells.backend.NumbaBackend.combine`)."""
        if self.advect != "translate":
            return None
        return self.ops.shift(*self.displacement(levels, order, dt, ratio))

    # ---- explicit part ------------------------------------------------------------------
    def explicit(self, phih, theta, v_prev=None, origin=None) -> Rates:
        """The explicit rates at one time level (see :class:`Rates`). ``v_prev``: the
        previous step's cell velocities ``(2, cell)``, used by the implicit coupling;
        ``origin``: where each cell's field sits on the box ``(cell, 2)`` (per-cell
        windows; unused on the box)."""
        self.geometry.check_origin(origin, self.n)
        if self.fused:
            if self.velocity == "local":
                return self._explicit_fused_local(phih, theta, origin)
            return self._explicit_fused(phih, theta, v_prev, origin)
        return self._explicit_numpy(phih, theta, v_prev, origin)

    def _buffers(self):
        """Transform plans and work arrays of the fused path, built on first use."""
        if self._buf is None:
            g, n = self.grid, self.n
            plan = self.ops.plan
            b = {"inv_phi": plan(n, inverse=True)}
            if self.velocity == "local":
                # the pointwise velocity reads grad phi_i
                b["inv_gx"] = plan(n, inverse=True)
                b["inv_gy"] = plan(n, inverse=True)
            if self.needs_lap:
                b["inv_lap"] = plan(n, inverse=True)
            # the rate in an array of its own, not over lap phi: a pass that reads lap
            # and writes an array that overlaps it fails the compiler's runtime overlap
            # check and runs unvectorised, 1.3-1.4 times as long
            # (validation/pass_costs.py), for one more field of memory per cell
            b["fwd"] = plan(n, inverse=False)
            w = g.parseval_w
            scale = 1.0 / (g.nx * g.ny)
            b["w"] = _kernels.interleave(np.broadcast_to(w, g.fshape))
            b["wxx"] = _kernels.interleave(w * (g.kx * g.kx - g.ky * g.ky))
            b["wxy"] = _kernels.interleave(w * (g.kx * g.ky))
            b["k2s"] = _kernels.interleave(-scale * g.k2)
            b["scale"] = g.dtype.type(scale)
            b["ikx"] = np.ascontiguousarray(g.ikx[0])
            b["iky"] = np.ascontiguousarray(g.iky[:, 0])
            b["sxx"] = np.zeros(g.fshape, g.cdtype)
            b["sxy"] = np.zeros(g.fshape, g.cdtype)
            b["no_lap"] = np.zeros((1, 1, 1), g.cdtype)   # prepare_spectra without lap
            if self.velocity == "local":
                # i k / (nx ny): the inverse transforms' normalisation folded in
                b["kx_s"] = np.ascontiguousarray((g.ikx[0] * scale).astype(g.cdtype).imag)
                b["ky_s"] = np.ascontiguousarray((g.iky[:, 0] * scale).astype(g.cdtype).imag)
            # the pressure on the box, zeros for unread box fields
            shape, dt = self.box.shape, self.box.dtype
            b["box"] = {k: np.zeros(shape, dt)
                        for k in ("P", "zeros")}
            b["nocover"] = (False, 0.0, np.zeros((1, 1), np.int32),
                            np.zeros((1, 1, 1), np.int32))
            self._buf = b
        return self._buf

    def _fields(self, phih, b, want_stress):
        """The spectra pass and the inverse transforms of the fused path: ``(phi, lap,
        area, Dxx, Dxy, t)`` with ``lap`` ``None`` when nothing reads it, ``t`` the clock
        after them; with ``want_stress`` the active-stress spectra go to ``b["sxx"],
        b["sxy"]``."""
        n, rv = self.n, self.grid.dtype   # complex arrays enter as interleaved real views
        inv_phi, inv_lap = b["inv_phi"], b.get("inv_lap")
        area, Dxx, Dxy = np.empty(n), np.empty(n), np.empty(n)
        c_stress = self.terms.stress.c if want_stress else 0.0
        t = time.perf_counter()
        self.ops.kernels.prepare_spectra(
            phih.view(rv), b["scale"], b["k2s"], b["wxx"], b["wxy"], b["w"],
            inv_phi.input_array.view(rv),
            (inv_lap.input_array if inv_lap is not None else b["no_lap"]).view(rv),
            inv_lap is not None, Dxx, Dxy, area, b["sxx"].view(rv), b["sxy"].view(rv),
            c_stress, want_stress)
        t = self._tick("spectra", t)
        inv_phi.execute()
        lap = None
        if inv_lap is not None:
            inv_lap.execute()
            lap = inv_lap.output_array
        t = self._tick("transforms", t)
        return inv_phi.output_array, lap, area, Dxx, Dxy, t

    def _sums(self, phi, lap, Dxx, Dxy, frames, b, want_pressure=True):
        """The fused scatter of the sums over cells onto the box (:func:`kernels.
        cell_sums`) and the pressure from them; returns ``(P, stress_hat, sums, t)``:
        ``P`` (``None`` without pair terms or without ``want_pressure``), the spectra of
        the active stress (summed on the box from windows; from the spectra pass on the
        box; ``None`` without), ``sums["Q"], sums["LS"]`` for the local pass (zeros
        where unread)."""
        T, box = self.terms, b["box"]
        adh = self.has_adhesion
        stress = self.has_active_stress and not self.stress_from_spectra
        t = time.perf_counter()
        P = None
        sums = {"Q": box["zeros"], "LS": box["zeros"]}    # unread without pair terms
        if self.interacting or stress:
            NY, NX = self.box.shape
            pressure = self.interacting and want_pressure
            Q, Q4, S, LS, Tt, SXX, SXY = self.ops.kernels.cell_sums(
                phi, lap if lap is not None else phi, *frames, *self._real(Dxx, Dxy), adh,
                stress, pressure, NY, NX)
            sums = {"Q": Q, "LS": LS if adh else box["zeros"], "SXX": SXX, "SXY": SXY}
            if pressure:
                self.ops.kernels.pressure(Q, Q4, S, LS, Tt, *self._real(*T.pressure()), adh,
                                          box["P"])
                P = box["P"]
        t = self._tick("pressure", t)
        sh = None
        if stress:
            sh = self._box_transforms().rfft2(sums["SXX"], sums["SXY"]) * T.stress.c
        elif self.has_active_stress:
            sh = (b["sxx"], b["sxy"])
        return P, sh, sums, t

    def _explicit_fused(self, phih, theta, v_prev=None, origin=None) -> Rates:
        """:meth:`_explicit_numpy` for the cell formulation, fused (see module doc), on
        either geometry.

        Passes over the cell fields: one over the spectra (inverse-transform inputs,
        areas, deformation tensors, the box's active stress), the inverse transforms of
        ``phi`` (and ``lap phi`` with adhesion), one scatter of the sums over cells onto
        the box, one pass for the local rate and the cell forces, the forward transform.
        Box fields (``P``, ``G``, ``div sigma_D``) cost 1/N of that."""
        m, n = self.m, self.n
        b = self._buffers()
        box = b["box"]
        frames = self.geometry.frames(origin)
        fwd = b["fwd"]
        phi, lap, area, Dxx, Dxy, t = self._fields(phih, b, self.stress_from_spectra)
        P, sh, sums, t = self._sums(phi, lap, Dxx, Dxy, frames, b)
        G = self._forces_field(P, sh, self._box_transforms())
        coupled = G is not None
        if not coupled:
            G = (box["zeros"], box["zeros"])    # unread
        t = self._tick("scalar", t)
        fx, fy = np.zeros(n), np.zeros(n)
        cover = self._cover_args(coupled)
        poly, q, ls, lc = self._real(*self.terms.rate_coefficients(area))
        # lap only where it is read (phi stands in, unread)
        lap_in = lap if lap is not None and lc != 0.0 else phi
        dropped = self.ops.kernels.local_rate(
            phi, lap_in, *frames, poly, q, ls, lc, sums["Q"], sums["LS"], G[0], G[1],
            coupled, *self._real(self.grid.dA), fwd.input_array, fx, fy, *cover)
        t = self._tick("local", t)
        Nh = self._forward(b, fwd)
        t = self._tick("forward", t)
        vx, vy = self._velocities(phi, fx, fy, theta, v_prev, origin, cover[0], dropped)
        t = self._tick("coupling", t)
        self.terms.add_fourier_rate(Nh, phih, self.grid.k2)
        if self.advect == "explicit":
            self.ops.kernels.advect_explicit(Nh, phih, b["ikx"], b["iky"], vx, vy)
        self._tick("fourier", t)
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vx, vcy=vy, vx=vx, vy=vy)

    def _velocities(self, phi, fx, fy, theta, v_prev, origin, covered=False, dropped=0):
        """Rigid cells: ``xi V_i = F_i + alpha p_i`` (the forces ``F`` projected in the
        pass), through the implicit coupling when there is one (``covered``: its cover
        filled in the pass)."""
        T = self.terms
        if T.polar is not None:
            px, py = T.polar.coefficients(theta)
            fx += px
            fy += py
        c = self.coupling
        if c is None:
            xi = T.friction.xi
            return fx / xi, fy / xi
        if covered:
            return c.velocities(phi, fx, fy, v_prev, covered=True, origin=origin,
                                dropped=dropped)
        # no cover from the pass (numpy path): the coupling's own, on whole-box fields
        return c.velocities(self.geometry.to_box(phi, origin), fx, fy, v_prev)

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
        return self._buffers()["nocover"]

    def _forces_field(self, P, stress_hat, transforms=None):
        """``G = div sigma_D - grad P`` on the box from ``P`` and the stress spectra
        ``(sxx, sxy)``; ``None`` when there is neither. ``transforms``: the fused path's
        :class:`spectralcells.grid.BoxTransforms` (``G`` is then its array, valid until
        the next step), else the box grid's own transforms."""
        g = self.box
        ft = g if transforms is None else transforms
        Gh = None
        if P is not None:
            Ph = ft.rfft2(P)
            Gh = np.stack([-g.ikx[0] * Ph, -g.iky[:, 0, None] * Ph])
        if stress_hat is not None:
            fh = self.terms.stress.divergence_hat(*stress_hat, g)
            Gh = fh if Gh is None else Gh + fh
        return None if Gh is None else ft.irfft2(Gh)

    def _box_transforms(self):
        """The fused path's planned transforms of box fields (built on first use)."""
        b = self._buffers()
        if "box_ft" not in b:
            b["box_ft"] = BoxTransforms(self.box)
        return b["box_ft"]

    # ---- the pointwise formulation (model.velocity = "local"), fused ---------------------
    def _explicit_fused_local(self, phih, theta, origin=None) -> Rates:
        """The pointwise formulation (eq. 2 read literally) on the fused kernels, on
        either geometry: the spectra pass, four inverse transforms (``phi``, ``lap
        phi``, ``grad phi``), one scatter of the sums over cells onto the box (``sum
        phi^2`` for repulsion, ``sum lap phi`` for adhesion's part of ``dF/dphi``, the
        active stress on windows), ``div sigma_D`` on the box, one pass
        (:func:`kernels.local_rate_pointwise`) for the rate, the forward transform. The
        centre-of-mass velocity is the rate of change of the circular-mean centre (two
        Fourier modes per cell)."""
        T, n = self.terms, self.n
        b = self._buffers()
        box = b["box"]
        fwd = b["fwd"]
        stress = self.has_active_stress
        frames = self.geometry.frames(origin)
        phi, lap, area, Dxx, Dxy, t = self._fields(phih, b, self.stress_from_spectra)
        gx_plan, gy_plan = b["inv_gx"], b["inv_gy"]
        rv = self.grid.dtype
        self.ops.kernels.gradient_inputs(phih.view(rv), b["kx_s"], b["ky_s"],
                                         gx_plan.input_array.view(rv),
                                         gy_plan.input_array.view(rv))
        gx_plan.execute()
        gy_plan.execute()
        t = self._tick("transforms", t)
        # the pressure is not used here, only the sums (Q and LS)
        _, sh, sums, t = self._sums(phi, lap, Dxx, Dxy, frames, b, want_pressure=False)
        F = (box["zeros"], box["zeros"])     # unread without active stress
        if sh is not None:
            F = self._box_transforms().irfft2(T.stress.divergence_hat(*sh, self.box))
        t = self._tick("scalar", t)
        if T.polar is not None:
            ax, ay = self._real(*T.polar.coefficients(theta))
        else:
            ax = ay = self._real(area)[0]    # unread (in the kernels' precision)
        poly, q, ls, lc = self._real(*T.rate_coefficients(area))
        dls, dl = self._real(*T.derivative_coefficients(area)[2:])
        speed2 = np.empty(n)
        self.ops.kernels.local_rate_pointwise(
            phi, lap, gx_plan.output_array, gy_plan.output_array, *frames, poly, q, ls, lc,
            dls, dl, sums["Q"], sums["LS"], F[0], F[1], ax, ay, stress, T.polar is not None,
            *self._real(T.friction.mobility), fwd.input_array, speed2)
        t = self._tick("local", t)
        Nh = self._forward(b, fwd)
        t = self._tick("forward", t)
        self.terms.add_fourier_rate(Nh, phih, self.grid.k2)
        vcx, vcy = self._com_velocity(phih, Nh)
        self._tick("fourier", t)
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vcx, vcy=vcy,
                     speed=float(np.sqrt(speed2.max())))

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

    # ---- the reference ------------------------------------------------------------------
    def _reference_fields(self, phih, origin):
        """What the reference evaluates first: ``(f, Dxx, Dxy, sh)``, the cells' fields
        (:class:`spectralcells.terms.Fields`: ``phi``, areas, ``lap phi`` when read, the
        sums over cells gathered at each cell's points), the deformation tensors and the
        active stress's spectra on the box (``None`` without)."""
        T, g, geo, o = self.terms, self.grid, self.geometry, origin
        phi = g.irfft2(phih)
        area = physics.areas(phi, g.dA)
        # Cheap (Parseval on the spectra) and always written out, so always computed.
        Dxx, Dxy = physics.deformation_tensor(phih, g)
        lap = g.irfft2(-g.k2 * phih) if self.needs_lap else None
        Qb = LSb = None
        if self.interacting:
            Qb = geo.scatter(phi * phi, o)
            LSb = geo.scatter(lap, o) if lap is not None else None
        f = _terms.Fields(phi=phi, area=area, lap=lap,
                          Q=None if Qb is None else geo.gather(Qb, o),
                          LS=None if LSb is None else geo.gather(LSb, o))
        sh = None
        if self.has_active_stress:
            sh = T.stress.reference_hat(phi, Dxx, Dxy, lambda a: geo.scatter(a, o), self.box)
        return f, Dxx, Dxy, sh

    def _active_force_at_cells(self, sh, origin):
        """``div sigma_D`` from its stress spectra ``sh`` on the box, read at each cell's
        points (two ``(cell, ny, nx)`` fields); ``None`` without active stress."""
        if sh is None:
            return None
        geo = self.geometry
        F = self.box.irfft2(self.terms.stress.divergence_hat(*sh, self.box))
        return geo.gather(F[0], origin), geo.gather(F[1], origin)

    def pointwise_velocity(self, phih, theta, origin=None):
        """Eq. 2's velocity at every point of every cell, ``v_i = (dF/dphi_i grad phi_i
        + alpha phi_i p_i + div sigma_D) / xi``: ``(vx, vy)``, each ``(cell, ny, nx)`` on
        the cells' grid, from the reference expressions (what the local formulation's
        step advects with; for analysis, :func:`spectralcells.analysis.
        pointwise_velocity_field`)."""
        if self.velocity != "local":
            raise ValueError("the pointwise velocity is the local formulation's "
                             "(model.velocity = 'local'); rigid cells move with one "
                             "velocity each (the dataset's vel_x, vel_y)")
        self.geometry.check_origin(origin, self.n)
        T = self.terms
        f, _, _, sh = self._reference_fields(phih, origin)
        return T.advection.velocity(
            *self._eq2_arguments(f, phih, theta, self._active_force_at_cells(sh, origin)))

    def _eq2_arguments(self, f, phih, theta, F):
        """The arguments of eq. 2's pointwise velocity (:meth:`spectralcells.terms.
        Advection.pointwise`): ``dF/dphi_i``, ``grad phi_i``, ``phi_i``, the polar force
        density (``None`` without) and ``F = div sigma_D`` at the cells' points."""
        T, g = self.terms, self.grid
        polar = None
        if T.polar is not None:
            polar = T.polar.reference(f.phi, *T.polar.coefficients(theta))
        return (T.reference(f, "all"), g.irfft2(g.ikx * phih), g.irfft2(g.iky * phih),
                f.phi, polar, F)

    def _explicit_numpy(self, phih, theta, v_prev=None, origin=None) -> Rates:
        """The reference: the terms' NumPy expressions (:mod:`spectralcells.terms`), the
        sums over cells by the geometry's scatter and gather."""
        T, g, geo, o = self.terms, self.grid, self.geometry, origin
        f, Dxx, Dxy, sh = self._reference_fields(phih, origin)
        phi, area = f.phi, f.area
        rate = -T.reference(f, "explicit")
        if self.velocity == "local":
            F = self._active_force_at_cells(sh, origin)
            args = self._eq2_arguments(f, phih, theta, F)
            vx, vy = T.advection.velocity(*args)
            if self.advect != "none":
                rate = rate - T.advection.advected(vx, vy, args[1], args[2])
            Nh = g.rfft2(rate)
            T.add_fourier_rate(Nh, phih, g.k2)
            vcx, vcy = self._com_velocity(phih, Nh)
            return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vcx, vcy=vcy,
                         speed=T.advection.support_speed(vx, vy, phi))
        # P = sum_j phi_j dF_int/dphi_j, by its definition
        P = geo.scatter(phi * T.reference(f, "interaction"), o) if self.interacting else None
        G = self._forces_field(P, sh)
        fx, fy = np.zeros(self.n), np.zeros(self.n)
        if G is not None:
            fx = np.sum(phi * geo.gather(G[0], o), axis=(1, 2)) * g.dA
            fy = np.sum(phi * geo.gather(G[1], o), axis=(1, 2)) * g.dA
        Nh = g.rfft2(rate)
        T.add_fourier_rate(Nh, phih, g.k2)
        vx, vy = self._velocities(phi, fx, fy, theta, v_prev, origin)
        if self.advect == "explicit":
            Nh -= T.advection.rigid(phih, vx, vy, g)
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vx, vcy=vy, vx=vx, vy=vy)
