"""The stepping loop: state in, state out, observers called at their intervals.

No I/O happens here; everything that watches a run (file output, progress bars,
checkpoints, guards) is an observer (:mod:`spectralcells.observers`).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from . import initial, physics, polarity
from . import relaxed as _relaxed
from .grid import Grid
from .model import CellLayer, Rates
from .timestepping import History, IMEXScheme, Integrator, get_scheme

# time.max_displacement's sub-steps of one step at most: a speed that needs more is a
# blow-up already under way, which the guards stop and name
MAX_SUBSTEPS = 64


@dataclass
class State:
    """Everything needed to continue a run exactly.

    ``phih``: spectra ``(cell, ny, nkx)``; ``theta``: polarity angles ``(cell,)``;
    ``history``: the multistep scheme's past levels; ``rng``: the noise generator;
    ``theta_drift``: the polarity drift at the previous level (second-order schemes);
    ``velocity``: the cell velocities ``(2, cell)`` of the previous step (the implicit
    velocity coupling solves for their increment, :mod:`spectralcells.coupling`);
    ``origin``: with per-cell windows (:mod:`spectralcells.windows`), where each
    cell's window sits on the grid ``(cell, 2)``, and ``phih`` is then on the windows.

    One-step schemes (SBDF1) advance ``phih`` in place: copy it to keep a level."""

    step: int
    time: float
    phih: np.ndarray
    theta: np.ndarray
    rng: np.random.Generator
    history: History = field(default_factory=History)
    theta_drift: np.ndarray | None = None
    velocity: np.ndarray | None = None
    origin: np.ndarray | None = None


@dataclass
class Frame:
    """What an observer sees at one time: the state and the rates evaluated from it."""

    state: State
    rates: Rates
    sim: "Simulation"

    @property
    def time(self) -> float:
        return self.state.time

    @property
    def step(self) -> int:
        return self.state.step

    @property
    def phi(self) -> np.ndarray:
        """The real fields on the cells' grid (the box, or each cell's window)."""
        return self.rates.phi

    def phi_on_box(self, dtype=None) -> np.ndarray:
        """The real fields on the whole box ``(cell, ny, nx)`` (output)."""
        return self.sim.geometry.to_box(self.rates.phi, self.state.origin, dtype)

    def series(self) -> dict[str, np.ndarray]:
        """The per-cell time series written to the output, each ``(cell,)``."""
        cx, cy = self.sim.centres(self.state)
        r = self.rates
        return {"com_x": cx, "com_y": cy, "vel_x": r.vcx, "vel_y": r.vcy,
                "theta": self.state.theta, "area": r.area, "D_xx": r.Dxx, "D_xy": r.Dxy}

    def free_energy(self) -> float:
        """``F`` of this frame (fused: one pass over ``phi`` and one over its spectra)."""
        layer = self.sim.layer
        return layer.geometry.free_energy(self.rates.phi, self.state.phih, self.rates.area,
                                          self.state.origin, layer.terms)


class Observer:
    """Base class: ``every`` is in steps; ``start``/``finish`` bracket a run."""

    every: int = 1

    def start(self, sim: "Simulation", state: State, total_steps: int) -> None:
        pass

    def __call__(self, frame: Frame) -> None:
        pass

    def finish(self, sim: "Simulation", state: State) -> None:
        pass


class Simulation:
    """One scene: grid, right-hand side, integrator and polarity rule.

    ``passive=True`` builds the relaxation dynamics (``alpha = zeta = 0``, no polarity).
    ``scheme``, ``ratio``: a scheme other than ``time.scheme`` and the ratio of its step
    to the one between the stored levels (the accuracy guard's doubled step,
    :class:`spectralcells.timestepping.Integrator`)."""

    def __init__(self, scene, grid: Grid | None = None, passive: bool = False,
                 scheme: IMEXScheme | None = None, ratio: float = 1.0):
        self.scene = scene
        nu = scene.numerics
        self.grid = grid or Grid(scene.domain.size, scene.domain.spacing, threads=nu.threads,
                                 planner=nu.planner, wisdom=nu.wisdom, dtype=nu.dtype)
        model = scene.model
        if passive:
            model = replace(model, alpha=0.0, zeta=0.0)
        self.passive = passive
        self.model = model
        self.n = scene.cells.count
        scheme = scheme or get_scheme(scene.time.scheme)
        # one-step schemes keep no rate past its step: the layer reuses one buffer
        reuse = scheme.stored_levels == 0
        # per-cell windows (numerics.window > 0): cells on small grids that follow them
        if nu.window:
            from .windows import WindowLayer, window_grid

            self.layer = WindowLayer(model, self.grid, window_grid(self.grid, nu.window),
                                     self.n, scene.cells.radius, advect=scene.advection,
                                     coupling=nu.coupling, dt=scene.time.dt,
                                     reuse_rate=reuse)
        else:
            self.layer = CellLayer(model, self.grid, self.n, scene.cells.radius,
                                   adhesion=nu.adhesion, advect=scene.advection,
                                   coupling=nu.coupling, dt=scene.time.dt, reuse_rate=reuse)
        self.cell_grid = self.layer.grid
        # where each cell's field lives (spectralcells.geometry): the box, or windows
        self.geometry = self.layer.geometry
        self.integrator = Integrator(scheme, self.layer, scene.time.dt, ratio=ratio,
                                     stabiliser=nu.stabiliser)
        # time.max_displacement's sub-steps (advance): their integrators by m, and a tally
        self._sub_integrators: dict[int, Integrator] = {}
        self.substeps = {"steps": 0, "extra": 0, "largest": 1}

    def time_phases(self, into: dict | None) -> None:
        """Accumulate the seconds of the layer's phases and of the integrator's step into
        the dict ``into`` from now on (:meth:`CellLayer.time_phases`,
        :meth:`Integrator.time_phases`); ``None`` stops."""
        self.layer.time_phases(into)
        self.integrator.time_phases(into)

    # ---- state -----------------------------------------------------------------------
    def state_from_fields(self, phi, theta, rng, time=0.0, step=0) -> State:
        """A state from whole-box fields ``phi`` (cut into windows when there are)."""
        phi, origin = self.geometry.place(phi)
        state = fields_to_state(self.cell_grid, phi, theta, rng, time, step)
        state.origin = origin
        return state

    def phi_on_box(self, state: State) -> np.ndarray:
        """The real fields of ``state`` on the whole box ``(cell, ny, nx)``."""
        return self.geometry.to_box(self.cell_grid.irfft2(state.phih), state.origin)

    def centres(self, state: State):
        """Centres of mass ``(x, y)`` of the cells of ``state``, each ``(cell,)``."""
        return self.geometry.centres(state.phih, state.origin)

    def evaluate(self, state: State) -> Rates:
        return self.layer.explicit(state.phih, state.theta, state.velocity, state.origin)

    def advance(self, state: State, rates: Rates) -> State:
        """One time step from ``state`` whose explicit ``rates`` are already evaluated.

        With ``time.max_displacement = d > 0`` (local formulation), a step that would
        carry a point farther than ``d``, ``dt rates.speed > d``, is taken as ``m =
        ceil(dt speed / d)`` steps of ``dt / m`` (at most :data:`MAX_SUBSTEPS`): the
        explicit pointwise advection against the implicit interface diffusion ``D`` is
        stable only while ``dt v^2`` stays below about ``2 D`` (docs/numerics.md,
        "Sub-steps"), which a squeezed cell's velocity passes for a few steps at strong
        activity. The multistep history belongs to one step length, so it restarts on
        entering the sub-steps and again after them (their first step is SBDF1's).
        Observers see the whole steps only; :attr:`substeps` counts what was
        sub-stepped."""
        m = self._substeps_needed(rates)
        if m == 1:
            return self._step(state, rates, self.integrator, self.scene.time.dt)
        integ = self._sub_integrators.get(m)
        if integ is None:
            integ = self._sub_integrators[m] = Integrator(
                self.integrator.scheme, self.layer, self.scene.time.dt / m,
                stabiliser=self.scene.numerics.stabiliser)
        step = state.step
        state.history.levels, state.theta_drift = [], None
        state.step = step * m            # so that the sub-steps' times are the run's
        for k in range(m):
            state = self._step(state, rates if k == 0 else self.evaluate(state), integ,
                               integ.dt)
        state.history.levels, state.theta_drift = [], None
        state.step = step + 1
        state.time = state.step * self.scene.time.dt
        self.substeps["steps"] += 1
        self.substeps["extra"] += m - 1
        self.substeps["largest"] = max(self.substeps["largest"], m)
        return state

    def _substeps_needed(self, rates: Rates) -> int:
        """``m`` of :meth:`advance`: 1 unless ``time.max_displacement`` is set and
        exceeded (a speed that is not finite is left to the guards, which name it)."""
        d = self.scene.time.max_displacement
        if not d or rates.speed is None or not np.isfinite(rates.speed):
            return 1
        return int(min(MAX_SUBSTEPS, max(1, np.ceil(self.scene.time.dt * rates.speed / d))))

    def _step(self, state: State, rates: Rates, integrator: Integrator, dt: float) -> State:
        """One step of length ``dt`` by ``integrator`` (:meth:`advance`)."""
        p = self.model.polarity
        phih = integrator.step(state.history, state.phih, rates)
        self.geometry.recentre(phih, state.origin, state.history.levels)
        theta = state.theta
        if not self.passive and self.model.alpha != 0.0:
            f = polarity.drift(p.mode, theta, p.J_pol, rates.vcx, rates.vcy, rates.Dxx, rates.Dxy)
            drifts = (f,)
            if integrator.scheme.order >= 2:
                if state.theta_drift is not None:
                    drifts = (f, state.theta_drift)
                state.theta_drift = f
            theta = polarity.advance(theta, dt, drifts, p.D_pol, state.rng)
        state.phih, state.theta = phih, theta
        if self.layer.coupling is not None:
            state.velocity = np.array([rates.vx, rates.vy])
        state.step += 1
        state.time = state.step * dt
        return state

    def run(self, state: State, steps: int, observers=()) -> State:
        """Advance ``steps`` steps, calling each observer on the frames at multiples of
        its ``every`` (counted from step 0, the first and last frames included when due)."""
        observers = list(observers)
        stop = state.step + steps
        for obs in observers:
            obs.start(self, state, steps)
        try:
            while True:
                due = [o for o in observers if state.step % max(1, o.every) == 0]
                if state.step >= stop and not due:
                    break
                rates = self.evaluate(state)
                if due:
                    frame = Frame(state, rates, self)
                    for o in due:
                        o(frame)
                if state.step >= stop:
                    break
                state = self.advance(state, rates)
        finally:
            for obs in observers:
                obs.finish(self, state)
        return state


def spectra(grid: Grid, phi) -> np.ndarray:
    """The half spectra the solver keeps of real fields ``phi`` ``(cell, ny, nx)`` on
    ``grid`` (Nyquist modes zero)."""
    return grid.drop_nyquist(grid.rfft2(np.asarray(phi, dtype=grid.dtype)))


def fields_to_state(grid: Grid, phi, theta, rng, time=0.0, step=0) -> State:
    """A :class:`State` at ``step`` from real fields ``phi`` ``(cell, ny, nx)``."""
    return State(step=step, time=time, phih=spectra(grid, phi),
                 theta=np.asarray(theta, float), rng=rng)


@dataclass
class Relaxation:
    """The passive relaxation before time 0, in a form that can be checkpointed and
    continued bit for bit.

    ``state``: the relaxation's own state (its ``step`` counts relaxation steps; its
    generator is never drawn from), ``None`` when ``cells.relax = 0``, and then ``phi``
    holds the initial fields (with windows: on the windows at ``origin``); ``rng``:
    the run's generator after placement (it draws the polarity angles next);
    ``theta``: the angles read from ``cells.file``, else ``None`` (drawn after
    relaxation)."""

    state: State | None
    rng: np.random.Generator
    theta: np.ndarray | None = None
    phi: np.ndarray | None = None
    origin: np.ndarray | None = None


def initial_discs(scene, rng):
    """``(centres, radii)`` of the initial discs of ``[cells]`` (``None`` for
    ``init = "file"``). Draws the placement from ``rng``."""
    c = scene.cells
    if c.init == "random":
        d = c.min_distance or c.radius
        return initial.random_centres(c.count, scene.domain.size, d, rng), 0.5 * c.radius
    if c.init == "positions":
        radii = c.radii if c.radii else (0.5 * c.radius,)
        radii = radii * c.count if len(radii) == 1 else radii
        return c.positions, radii
    return None


def start_relaxation(scene, geometry) -> Relaxation:
    """Place the cells (generator seeded with ``scene.seed``) and set up the relaxation
    at its step 0, on ``geometry`` (a :class:`Simulation`'s: discs are drawn on each
    cell's own grid, never on the whole box; a saved frame is placed on it)."""
    rng = np.random.default_rng(scene.seed)
    discs = initial_discs(scene, rng)
    if discs is not None:
        phi, origin = geometry.discs(discs[0], discs[1], scene.model.lam, scene.cells.profile)
        theta = None
    else:
        phi, theta, _ = initial.from_file(scene.cells.file, geometry.grid, scene.cells.count)
        phi, origin = geometry.place(phi)
    if scene.relax_steps <= 0:
        return Relaxation(None, rng, theta, phi, origin)
    state = fields_to_state(geometry.cell_grid, phi, np.zeros(scene.cells.count),
                            np.random.default_rng(0))
    state.origin = origin
    return Relaxation(state, rng, theta)


def relax(scene, phi, grid, steps: int, observers=(), state: State | None = None) -> np.ndarray:
    """Passive relaxation of ``phi`` for ``steps`` steps: the paper's route to confluence.

    ``state``: a relaxation state to continue instead (``phi`` is then ignored); it is
    advanced in place up to relaxation step ``steps``."""
    if state is None and steps <= 0:
        return phi
    sim = Simulation(scene.relaxation_scene(), grid=grid, passive=True)
    if state is None:
        state = sim.state_from_fields(phi, np.zeros(scene.cells.count),
                                      np.random.default_rng(0))
    state = sim.run(state, steps - state.step, observers)
    return sim.phi_on_box(state)


def initial_state(scene, sim: Simulation | None = None, relax_observers=(),
                  relaxation: Relaxation | None = None,
                  relaxed=None) -> tuple[Simulation, State]:
    """The state at time 0: initial fields, passive relaxation, random polarities.

    Random numbers come from one generator seeded with ``scene.seed``, drawn in the
    order placement, polarity angles, then the noise of the run. ``relaxation``: a
    relaxation to continue (from a checkpoint, or set up by :func:`start_relaxation`
    so that observers can see it); the result is the same bit for bit. ``relaxed``: a
    directory of relaxed states (:mod:`spectralcells.relaxed`): the relaxation is
    read from it when it holds this scene's, and written to it when it did not."""
    sim = sim or Simulation(scene)
    geo = sim.geometry
    rel = relaxation if relaxation is not None else start_relaxation(scene, geo)
    if rel.state is None:
        phih, origin = spectra(sim.cell_grid, rel.phi), rel.origin
    else:
        kept = _relaxed.load(relaxed, scene) if relaxed is not None else None
        if kept is None:
            passive = Simulation(scene.relaxation_scene(), grid=sim.grid, passive=True)
            st = passive.run(rel.state, scene.relax_steps - rel.state.step,
                             relax_observers)
            kept = (st.phih, st.origin)
            if relaxed is not None:
                try:
                    _relaxed.save(relaxed, scene, *kept)
                except OSError as exc:    # a cache only: the run goes on without it
                    warnings.warn(f"the relaxed state was not kept in {str(relaxed)!r}: "
                                  f"{exc.strerror or exc}", stacklevel=2)
        phih, origin = geo.from_relaxation(*kept)
    theta = rel.theta
    if theta is None:
        theta = polarity.wrap(rel.rng.uniform(-np.pi, np.pi, scene.cells.count))
    return sim, State(step=0, time=0.0, phih=phih, theta=np.asarray(theta, float),
                      rng=rel.rng, origin=origin)
