"""Guards: cheap consistency checks that stop a run which has gone wrong.

A run that diverges must say so at once instead of writing NaN (or, worse, plausible
looking garbage) for hours. Each check is a pure function of the arrays a frame
already holds; :class:`DivergenceGuard` runs them every few steps and raises
:class:`SimulationDiverged` with a message naming the check, the cell, the time and a
likely remedy. Thresholds are keys of ``[guards]``; the measurements on healthy and
broken runs that set them are in ``docs/reliability.md`` (Guard calibration). The
checks, in the order they run:

``finite``       NaN or Inf anywhere in ``phi``.
``range``        ``phi`` outside ``[-0.5, 1.5]`` (the double well keeps a healthy field
                 within a few per cent of ``[0, 1]``), the upper bound raised by as
                 much as the area constraint lifts a squeezed cell's bulk above 1
                 (:func:`spectralcells.terms.bulk_value`: 1.43 at half its area, 1.5
                 at 38 %, at the paper's parameters). Strong activity squeezes cells
                 that far (the rigid layer at ``zeta = 0.06``), and the largest ``phi``
                 of such a layer is that bulk value, 0.01-0.035 below it on average, at
                 any step (``validation/range_check.py``, docs/reliability.md).
``leak``         more than half of a cell's area ``int phi^2`` lies where ``phi < 1/2``:
                 the cell has dissolved into the background.
``area``         a cell's area ``A_i`` grew more than 20 % above ``pi R^2``, or collapsed
                 below 20 % of it. The band is one-sided on purpose: in a confluent
                 layer every other force compresses cells, and healthy runs sit well
                 *below* ``pi R^2`` (``int phi^2`` counts the interfaces at less than
                 their width and the area term is soft), so a symmetric band would stop
                 healthy runs. Growth beyond the target has no physical cause: it is an
                 overshooting area constraint or two cells merging. A cell is only
                 watched once its area has been inside the band.
``grid-scale``   the power spectrum of a cell rises towards the grid scale. This is
                 the signature of a numerical instability that the range check cannot
                 see: explicit adhesion at too large a ``dt`` grows a checkerboard
                 until the double well saturates it, so ``phi`` stays in range while the
                 solution is garbage. A healthy field's spectrum decays with ``|k|`` (a
                 tanh interface of width ``lam`` decays like ``exp(-pi lam |k| / 2)``),
                 whatever ``lam`` and ``h``; so the check compares the mean power per
                 mode in the top shell ``0.8 < max(|kx|, |ky|)/k_N <= 1`` with the shell
                 below it (``0.6 .. 0.8``) and fires when the top one is 1.5 times
                 larger. A relative measure, because an absolute one (the fraction of
                 power beyond ``0.8 k_N``) overlaps between healthy thin interfaces and
                 broken runs.
``ringing``      the cell velocities jitter from one step to the next: the median over
                 cells of ``|V^n - V^{n-1}| / (|V^n| + |V^{n-1}|)`` exceeds 0.25 at two
                 consecutive checks. The explicit velocity coupling of overlapping
                 cells is then unstable: it grows for tens of time units at a plausible
                 ``phi`` before the range check sees it. Heavily overlapping discs
                 jitter as they push apart in the first steps but settle within about
                 ten steps, hence the second look. Cells slower than ``0.001 lam/dt``
                 (a displacement of 0.1 % of the interface width per step) count as
                 steady: a jammed layer's velocities can be that small, and their
                 direction wanders from step to step without growing, while a ringing
                 instability grows through that speed within a few steps.
``window``       (per-cell windows only, ``numerics.window``) more than 1 % of a cell's
                 ``int phi^2`` lies within two grid points of its window's edge: the cell
                 has outgrown its window (an elongated cell under strong activity), and
                 the periodic window would wrap it onto itself.
``spike``        one cell's velocity changes within one step by more than 15 times the
                 median cell speed: ``|V_i^n - V_i^{n-1}| > 15 s`` with ``s`` the larger
                 of the median of ``|V_j|`` at steps ``n`` and ``n-1`` and the floor
                 ``0.01 lam/dt``. It sees a single cell oscillating (its velocity
                 reversing from step to step) while the rest of the layer is fine, which
                 the median of the ringing check cannot see. The velocity change is the
                 sharper signal (about twice the speed in a reversal, small in any
                 healthy motion); the speed itself is not used, since healthy cells reach
                 several times the median speed. The median at the step before is in
                 ``s`` so that a layer decelerating from a start-up transient does not
                 fire; the floor (a velocity that moves a cell by 1 % of the interface
                 width per step) keeps a layer at rest, whose median speed is round-off,
                 from firing. Unlike the other checks this one runs on every step (a
                 spike lasts a few steps); it sees only the ``2 x cell`` velocities, tens
                 of microseconds a step.

These checks stop a run that breaks; the one that stops a run which is merely
inaccurate (its time-stepping error, measured by step doubling, above
``guards.accuracy``) is :mod:`spectralcells.accuracy`.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels as _kernels
from .simulation import Observer
from .terms import bulk_value
from .windows import WINDOW_EDGE_WIDTH

PHI_RANGE = (-0.5, 1.5)
AREA_RANGE = (-0.8, 0.2)    # allowed A_i / (pi R^2) - 1
LEAK_FRACTION = 0.5
GRID_SCALE_RATIO = 1.5
RINGING = 0.25
SPIKE = 15.0
WINDOW_EDGE = 0.01          # largest fraction of int phi^2 near a window's edge
SPIKE_FLOOR = 0.01          # of lam / dt: the smallest speed a spike is measured against
RINGING_FLOOR = 0.001       # of lam / dt: slower cells count as steady in the ringing check


# the narrowest gap, in cell radii, that the window check's remedy leaves between a window
# and its own periodic image on the box: the local formulation's SBDF2 diverged on the
# paper's box of 108 with windows of 96 (a gap of 12 = 3 R) and ran with 88 (5 R) and 80
# (docs/reliability.md, "Windows nearly the size of the box")
WINDOW_IMAGE_GAP = 5.0


def larger_window(window: float, box: float, radius: float) -> float:
    """The window the ``window`` check asks for after ``window``: 1.5 times it, but no
    larger than leaves :data:`WINDOW_IMAGE_GAP` radii to the window's periodic image on
    a box of side ``box``; 0 (the whole box) where no such window is larger."""
    most = box - WINDOW_IMAGE_GAP * radius
    if most <= window:
        return 0.0
    return min(1.5 * window, float(int(most)))


class SimulationDiverged(RuntimeError):
    """A guard found the state unusable; the message says which check, where, and why.

    ``check`` is the name of the failed check, ``cell`` the cell (or ``None``), ``time``
    the simulation time of the bad frame."""

    def __init__(self, message, check: str = "", cell: int | None = None,
                 time: float = math.nan):
        super().__init__(message)
        self.check, self.cell, self.time = check, cell, time


# ---------------------------------------------------------------------------------------
# the checks as pure functions of arrays; each returns one number per cell

def phi_extremes(phi):
    """Per-cell ``(min, max)`` of ``(cell, ny, nx)`` fields; NaN propagates into both."""
    return phi.min(axis=(1, 2)), phi.max(axis=(1, 2))


def range_and_outside(phi):
    """:func:`phi_extremes` and the ``sum phi^2`` where ``phi < 1/2`` of
    :func:`leak_fraction`, per cell: one fused pass with numba (the guard checks every
    written frame, where three NumPy passes cost as much as a tenth of a frame's
    writing), else the NumPy expressions."""
    if not _kernels.AVAILABLE:
        lo, hi = phi_extremes(phi)
        return lo, hi, np.einsum("ijk,ijk->i", phi, np.where(phi < 0.5, phi, 0.0))
    n = phi.shape[0]
    lo, hi, outside = np.empty(n, phi.dtype), np.empty(n, phi.dtype), np.empty(n)
    _kernels.range_and_outside(phi, lo, hi, outside)
    return lo, hi, outside


def leak_fraction(phi, total=None, outside=None):
    """Fraction of each cell's ``int phi^2`` that lies where ``phi < 1/2``, ``(cell,)``.
    ``total``: ``sum phi^2`` per cell when already known (the area over ``dA``);
    ``outside``: the sum where ``phi < 1/2``, when :func:`range_and_outside` has it."""
    if total is None:
        total = np.einsum("ijk,ijk->i", phi, phi)
    if outside is None:
        outside = range_and_outside(phi)[2]
    return outside / np.maximum(total, np.finfo(float).tiny)


def area_drift(area, R):
    """Relative departure ``A_i / (pi R^2) - 1`` of each cell's area from its target."""
    return np.asarray(area) / (math.pi * R * R) - 1.0


def velocity_jitter(vx, vy, vx_prev, vy_prev, floor=0.0):
    """``|V^n - V^{n-1}| / (|V^n| + |V^{n-1}|)`` per cell: 0 for a steady velocity,
    1 for one that reverses every step, ``(cell,)``. Cells with
    ``|V^n| + |V^{n-1}| <= floor`` count as steady (0): a resting cell's velocity is
    round-off, whose direction means nothing."""
    num = np.hypot(vx - vx_prev, vy - vy_prev)
    den = np.hypot(vx, vy) + np.hypot(vx_prev, vy_prev)
    return np.where(den > floor, num / np.maximum(den, np.finfo(float).tiny), 0.0)


def velocity_spike(vx, vy, vx_prev, vy_prev, floor=0.0):
    """``|V_i^n - V_i^{n-1}| / s`` per cell, ``(cell,)``: how much each cell's velocity
    changed in one step, in units of the layer's typical speed ``s``, the larger of the
    median cell speeds at the two steps and ``floor``."""
    s = max(float(np.median(np.hypot(vx, vy))), float(np.median(np.hypot(vx_prev, vy_prev))),
            floor, np.finfo(float).tiny)
    return np.hypot(vx - vx_prev, vy - vy_prev) / s


def spectral_shells(grid, inner=0.6, middle=0.8):
    """Weights ``(mid, top)``, each ``(ny, nkx)``, that average the power per mode of a
    half spectrum over the square shells ``inner < max(|kx|,|ky|)/k_N <= middle`` and
    ``middle < ... <= 1`` (``k_N = pi/h``, the Nyquist wavenumber). Half-spectrum
    columns that stand for two modes count twice."""
    kn = math.pi / grid.h
    kx = np.abs(grid.kx_full)[None, :]
    ky = np.abs(grid.ky_full)[:, None]
    kmax = np.maximum(kx, ky) / kn
    w = np.broadcast_to(grid.parseval_w, kmax.shape)
    out = []
    for lo, hi in ((inner, middle), (middle, 1.0 + 1e-12)):
        sel = (kmax > lo) & (kmax <= hi)
        ww = np.where(sel, w, 0.0)
        out.append(ww / ww.sum())
    return tuple(out)


def grid_scale_ratio(phih, shells):
    """Mean power per mode in the top shell over that in the shell below, ``(cell,)``.

    Healthy fields: below 1 (measured 0.03 .. 0.9, see ``validation/STABILITY.md``);
    a grid-scale instability: 2 .. 30."""
    mid, top = shells
    if _kernels.AVAILABLE:
        pm, pt = np.empty(phih.shape[0]), np.empty(phih.shape[0])
        _kernels.shell_powers(phih, mid, top, pm, pt)
    else:
        p2 = phih.real * phih.real + phih.imag * phih.imag
        pm = np.einsum("ijk,jk->i", p2, mid)
        pt = np.einsum("ijk,jk->i", p2, top)
    return pt / np.maximum(pm, np.finfo(float).tiny)


# ---------------------------------------------------------------------------------------

class DivergenceGuard(Observer):
    """Runs the checks of this module every ``every`` steps (and whenever an observer
    that writes, the netCDF writer or the checkpointer, asks through :meth:`check`).

    ``phase`` names the part of the run in messages (``"relaxation"`` or ``"run"``).
    Any check can be switched off by passing ``None`` for its threshold. The observer
    is called every step, where it keeps the ``2 x cell`` velocities (the ringing and
    spike checks compare two consecutive steps) and runs the spike check; the other
    checks run every ``every``."""

    def __init__(self, every: int = 20, phi_range=PHI_RANGE, area_range=AREA_RANGE,
                 leak=LEAK_FRACTION, grid_scale=GRID_SCALE_RATIO, ringing=RINGING,
                 spike=SPIKE, window_edge=WINDOW_EDGE, phase: str = "run"):
        self.period = max(1, int(every))
        self.every = 1
        self.ringing = ringing
        self.spike = spike
        self.prev = None
        self.rang = 0          # consecutive checks that found ringing
        self.phi_range = phi_range
        self.area_range = area_range
        self.leak = leak
        self.window_edge = window_edge
        self.grid_scale = grid_scale
        self.phase = phase
        self.last_step = None
        self.watched = None
        self.shells = None
        self.stop = None

    @classmethod
    def from_scene(cls, scene, phase: str = "run", every: int | None = None):
        """The guard configured by the scene's ``[guards]`` section."""
        g = scene.guards
        return cls(every=g.every if every is None else every, phi_range=(g.phi_min, g.phi_max),
                   area_range=(g.area_min - 1.0, g.area_max - 1.0), leak=g.leak,
                   grid_scale=g.grid_scale, ringing=g.ringing, spike=g.spike,
                   window_edge=g.window_edge, phase=phase)

    def start(self, sim, state, total_steps):
        self.prev = None
        self.rang = 0
        self.last_step = None
        self.watched = np.zeros(sim.n, dtype=bool)
        self.shells = spectral_shells(sim.cell_grid)
        self.stop = state.step + total_steps

    def __call__(self, frame):
        # the last frame of the phase too: a relaxation whose length is not a multiple
        # of guards.every would otherwise hand a broken state to the run, whose guard
        # then reported it "at t = 0 (run, step 0)"
        if frame.step % self.period == 0 or frame.step == self.stop:
            self.check(frame)
            self.check_ringing(frame)
        self.check_spike(frame)
        r = frame.rates
        if (self.ringing is not None or self.spike is not None) and r.vcx is not None:
            self.prev = (frame.step, np.array(r.vcx, copy=True), np.array(r.vcy, copy=True))

    def where(self, frame) -> str:
        """When a frame is, in the words of its phase: the relaxation counts its own
        time from 0 to ``cells.relax``, before the run's t = 0."""
        if self.phase == "relaxation":
            relax = frame.sim.scene.cells.relax
            return (f"at relaxation time {frame.time:g} of cells.relax = {relax:g} "
                    f"(relaxation step {frame.step}, before the run's t = 0)")
        return f"at t = {frame.time:g} ({self.phase}, step {frame.step})"

    def step_key(self, scene) -> str:
        """The key that sets the step of this guard's phase, as messages name it: the
        relaxation's own step where ``cells.relax_dt`` sets it (its scene's ``time.dt``
        is then that step, :meth:`spectralcells.scene.Scene.relaxation_scene`)."""
        if self.phase == "relaxation" and scene.cells.relax_dt:
            return "cells.relax_dt"
        return "time.dt"

    def check(self, frame) -> None:
        """Raise :class:`SimulationDiverged` if ``frame`` fails a check (once per step)."""
        if frame.step == self.last_step:
            return
        if self.shells is None:
            self.start(frame.sim, frame.state, 0)
        phi, t = frame.phi, frame.time
        scene = frame.sim.scene
        dt = scene.time.dt
        where = self.where(frame)
        key = self.step_key(scene)
        smaller = _smaller_step(scene, key)
        # only the checks known to depend on the step (NaN, the spectrum, the velocity
        # ringing and spikes) advise a smaller one; the others say what the state may
        # mean and how to tell
        halve = f"a run at half the {key} ({dt / 2:g}) tells a numerical cause"
        # the range and leak checks' events can also be the grid's: in the local
        # formulation at zeta = 0.06 a grid of half the spacing resolves them away
        # (validation/refine_check.py; docs/numerics.md, "Sub-steps")
        h = scene.domain.spacing
        finer = (f"{halve}, a run at half the domain.spacing ({h / 2:g}) an unresolved "
                 "interface")

        lo, hi, outside = range_and_outside(phi)
        bad = ~(np.isfinite(lo) & np.isfinite(hi))
        if bad.any():
            i = int(np.argmax(bad))
            self._fail("finite", i, t, f"check 'finite' failed: phi of cell {i} is NaN or Inf "
                       f"{where}: the time step is too large for this scene; {smaller}")
        if self.phi_range is not None:
            a, b = self.phi_range
            m, R = scene.model, scene.cells.radius
            # a squeezed cell's bulk sits above 1 (the area constraint): the same margin
            # above that value
            lift = bulk_value(m.gamma, m.lam, m.mu, R, frame.rates.area) - 1.0
            top = b + lift
            out = np.maximum(a - lo, hi - top)
            if out.max() > 0:
                i = int(np.argmax(out))
                squeezed = (f" (guards.phi_max {b:g} raised by the lift of the bulk value to "
                            f"{1 + lift[i]:.3g} of a cell squeezed to "
                            f"{area_drift(frame.rates.area, R)[i] + 1:.2f} pi R^2)"
                            ) if lift[i] > 0.005 else ""
                self._fail("range", i, t,
                           f"check 'range' failed: phi of cell {i} spans [{lo[i]:.3g}, "
                           f"{hi[i]:.3g}], outside [{a:g}, {top[i]:.3g}]{squeezed}, {where}: "
                           "the double well and the area constraint keep a healthy field "
                           "near [0, 1] and its bulk value, so this is a numerical "
                           f"blow-up or an unresolved interface (domain.spacing); {finer}")
        if self.leak is not None:
            f = leak_fraction(phi, frame.rates.area / frame.sim.grid.dA, outside)
            if f.max() > self.leak:
                i = int(np.argmax(f))
                self._fail("leak", i, t,
                           f"check 'leak' failed: cell {i} leaks, {100 * f[i]:.0f} % of its "
                           f"area int phi^2 lies where phi < 1/2 (allowed "
                           f"{100 * self.leak:.0f} %) {where}: it has dissolved into the "
                           "background, which strong activity (model.zeta, model.alpha) or "
                           f"a coarse domain.spacing can cause; {finer}")
        if self.window_edge is not None:
            # near the edge of each cell's frame: 0 on the box (periodic fields)
            f = frame.sim.geometry.edge_fraction(phi, frame.rates.area / frame.sim.grid.dA)
            if f.max() > self.window_edge:
                i = int(np.argmax(f))
                w = scene.numerics.window
                bigger = larger_window(w, min(scene.domain.size), scene.cells.radius)
                remedy = (f"use a larger numerics.window than {w:g} (e.g. {bigger:g}; with "
                          "--resume the run goes on from its last checkpoint on the larger "
                          "windows)" if bigger else
                          f"run on the whole box (numerics.window = 0; with --resume the run "
                          "goes on from its last checkpoint there): a window larger than "
                          f"{w:g} would leave less than {WINDOW_IMAGE_GAP:g} R to its own "
                          "periodic image, where the local formulation's SBDF2 diverges")
                self._fail("window", i, t,
                           f"check 'window' failed: cell {i} has outgrown its window, "
                           f"{100 * f[i]:.2g} % of its area int phi^2 lies within "
                           f"{WINDOW_EDGE_WIDTH} grid points of the window's edge (allowed "
                           f"{100 * self.window_edge:.2g} %) {where}: {remedy}")
        if self.area_range is not None:
            a, b = self.area_range
            d = area_drift(frame.rates.area, scene.cells.radius)
            inside = (d >= a) & (d <= b)
            self.watched |= inside
            off = np.where(self.watched & ~inside, np.maximum(a - d, d - b), 0.0)
            if off.max() > 0:
                i = int(np.argmax(off))
                R = scene.cells.radius
                if d[i] < a:
                    # measured on the quickstart scene at zeta = 0.2, alpha = 0.3: cells
                    # squeezed below 0.2 pi R^2 at dt = 0.125, 0.25 and 0.5 alike (minima
                    # 0.17, 0.09, 0.13 within 500 time units)
                    why = ("the cell may be squeezed by its neighbours, which can be "
                           "physical under strong activity (model.zeta, model.alpha); "
                           f"a run at half the {key} ({dt / 2:g}) that squeezes alike "
                           "says it is; if it is wanted, lower guards.area_min (now "
                           f"{1 + a:g}); a stiffer area constraint (model.mu) resists it")
                else:
                    why = ("growth beyond pi R^2 has no physical cause in the model: the "
                           "area constraint overshoots or two cells merged; "
                           f"{halve}, a stiffer model.mu holds the area closer")
                self._fail("area", i, t,
                           f"check 'area' failed: the area of cell {i} is {100 * d[i]:+.0f} % "
                           f"off pi R^2 = {math.pi * R * R:.4g} (allowed {100 * a:+.0f} % to "
                           f"{100 * b:+.0f} %) {where}: {why}")
        if self.grid_scale is not None:
            r = grid_scale_ratio(frame.state.phih, self.shells)
            if r.max() > self.grid_scale:
                i = int(np.argmax(r))
                hint = ("numerics.adhesion = 'implicit' or " if
                        scene.numerics.adhesion == "explicit" else "")
                self._fail("grid-scale", i, t,
                           f"check 'grid-scale' failed: the spectrum of cell {i} rises towards "
                           f"the grid scale (power per mode near Nyquist {r[i]:.3g}x that of "
                           f"the shell below) {where}: a numerical instability; use {hint}"
                           f"a smaller {key} than {dt:g} (e.g. {dt / 2:g})")
        self.last_step = frame.step

    def check_ringing(self, frame) -> None:
        """The ringing check, on the guard's own schedule only (it needs the velocities
        of the step before, and counts consecutive looks)."""
        r = frame.rates
        if self.ringing is None or self.prev is None or self.prev[0] != frame.step - 1 \
                or r.vcx is None:
            return
        s = frame.sim.scene
        floor = RINGING_FLOOR * s.model.lam / s.time.dt
        q = velocity_jitter(r.vcx, r.vcy, self.prev[1], self.prev[2], floor)
        med = float(np.median(q))
        self.rang = self.rang + 1 if med > self.ringing else 0
        if self.rang >= 2:
            i = int(np.argmax(q))
            dt = frame.sim.scene.time.dt
            self._fail("ringing", i, frame.time,
                       f"check 'ringing' failed: cell velocities jitter between steps "
                       f"(median |dV|/(|V|+|V'|) = {med:.2f} at two looks in a row, allowed "
                       f"{self.ringing:g}; worst cell {i}: {q[i]:.2f}) "
                       f"{self.where(frame)}: {_unstable_what(s, 'the')}; "
                       f"{_coupling_remedy(s, self.step_key(s))}")

    def check_spike(self, frame) -> None:
        """The spike check, on every step (it needs the velocities of the step before)."""
        r = frame.rates
        if self.spike is None or self.prev is None or self.prev[0] != frame.step - 1 \
                or r.vcx is None:
            return
        s = frame.sim.scene
        dt = s.time.dt
        floor = SPIKE_FLOOR * s.model.lam / dt
        q = velocity_spike(r.vcx, r.vcy, self.prev[1], self.prev[2], floor)
        i = int(np.argmax(q))
        if q[i] > self.spike:
            dv = float(np.hypot(r.vcx[i] - self.prev[1][i], r.vcy[i] - self.prev[2][i]))
            self._fail("spike", i, frame.time,
                       f"check 'spike' failed: the velocity of cell {i} changed by {dv:.3g} "
                       f"in one step, {q[i]:.1f} times the median cell speed "
                       f"{dv / q[i]:.3g} (allowed {self.spike:g}) {self.where(frame)}: "
                       f"{_unstable_what(s, ONE_CELLS)}; {_coupling_remedy(s, self.step_key(s))}")

    def _fail(self, check, cell, time, message):
        raise SimulationDiverged(message, check=check, cell=cell, time=time)


ONE_CELLS = "one cell's"


def _unstable_what(scene, whose: str) -> str:
    """What oscillating cell velocities say is unstable: the cell formulation's velocity
    coupling, or the local formulation's explicit pointwise advection (it has no
    coupling to solve)."""
    if scene.model.velocity == "local":
        return f"{whose} explicit pointwise advection (model.velocity = 'local') is unstable"
    return f"{whose} {scene.numerics.coupling} velocity coupling is unstable"


def _coupling_remedy(scene, key: str = "time.dt") -> str:
    """What to try when the cell velocities oscillate: the implicit coupling (stable to
    two to three times the explicit one's step, validation/STABILITY.md), else a
    smaller step."""
    smaller = _smaller_step(scene, key)
    if scene.numerics.coupling == "explicit" and scene.model.velocity == "cell":
        return f"set numerics.coupling = 'implicit' or {smaller}"
    return smaller


def _smaller_step(scene, key: str = "time.dt") -> str:
    """The step-dependent checks' remedy: a smaller step, and in the local formulation
    first sub-steps that bound a step's displacement (its explicit advection passes its
    stable step for a few steps where a cell is squeezed, docs/numerics.md
    "Sub-steps")."""
    dt = scene.time.dt
    smaller = f"try a smaller {key} than {dt:g} (e.g. {dt / 2:g})"
    if scene.model.velocity == "local" and not scene.time.max_displacement:
        return (f"set time.max_displacement = 0.4 (sub-steps where dt times the largest "
                f"pointwise speed passes it) or {smaller}")
    return smaller
