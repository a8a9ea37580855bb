"""The stepping loop: state in, state out, observers called at their intervals.

No I/O happens here; everything that watches a run (file output, progress bars,
checkpoints, guards) is an observer (:mod:`spectralcells.observers`).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import initial, physics, polarity
from .grid import Grid
from .model import CellLayer, Rates
from .timestepping import History, Integrator, get_scheme


@dataclass
class State:
    """Everything needed to continue a run exactly.

    ``phih``: spectra ``(cell, ny, nkx)``; ``theta``: polarity angles ``(cell,)``;
    ``history``: the multistep scheme's past levels; ``rng``: the noise generator;
    ``theta_drift``: the polarity drift at the previous level (second-order schemes);
    ``velocity``: the cell velocities ``(2, cell)`` of the previous step (the implicit
    velocity coupling solves for their increment, :mod:`spectralcells.coupling`).

    One-step schemes (SBDF1) advance ``phih`` in place: copy it to keep a level."""

    step: int
    time: float
    phih: np.ndarray
    theta: np.ndarray
    rng: np.random.Generator
    history: History = field(default_factory=History)
    theta_drift: np.ndarray | None = None
    velocity: np.ndarray | None = None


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
        return self.rates.phi

    def series(self) -> dict[str, np.ndarray]:
        """The per-cell time series written to the output, each ``(cell,)``."""
        cx, cy = physics.centre_of_mass(self.state.phih, self.sim.grid)
        r = self.rates
        return {"com_x": cx, "com_y": cy, "vel_x": r.vcx, "vel_y": r.vcy,
                "theta": self.state.theta, "area": r.area, "D_xx": r.Dxx, "D_xy": r.Dxy}

    def free_energy(self) -> float:
        """``F`` of this frame (fused: one pass over ``phi`` and one over its spectra)."""
        m = self.sim.scene.model
        return physics.free_energy_fused(self.rates.phi, self.state.phih, self.rates.area,
                                         self.sim.grid, m.lam, m.gamma, m.kappa, m.mu,
                                         m.omega, self.sim.scene.cells.radius)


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

    ``passive=True`` builds the relaxation dynamics (``alpha = zeta = 0``, no polarity)."""

    def __init__(self, scene, grid: Grid | None = None, passive: bool = False):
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
        advect = scene.advection
        self.layer = CellLayer(model, self.grid, self.n, scene.cells.radius,
                               adhesion=nu.adhesion,
                               advect="none" if advect == "translate" else advect,
                               coupling=nu.coupling, dt=scene.time.dt)
        self.integrator = Integrator(get_scheme(scene.time.scheme), self.layer, scene.time.dt,
                                     translate=advect == "translate")
        # one-step schemes keep no rate and no past level: buffers are reused in place
        self.layer.reuse_rate = self.integrator.stored_levels == 0
        self.integrator.in_place = self.integrator.stored_levels == 0

    # ---- state -----------------------------------------------------------------------
    def state_from_fields(self, phi, theta, rng, time=0.0, step=0) -> State:
        return fields_to_state(self.grid, phi, theta, rng, time, step)

    def evaluate(self, state: State) -> Rates:
        return self.layer.explicit(state.phih, state.theta, state.velocity)

    def advance(self, state: State, rates: Rates) -> State:
        """One time step from ``state`` whose explicit ``rates`` are already evaluated."""
        p = self.model.polarity
        dt = self.scene.time.dt
        phih = self.integrator.step(state.history, state.phih, rates)
        theta = state.theta
        if not self.passive and self.model.alpha != 0.0:
            f = polarity.drift(p.mode, theta, p.J_pol, rates.vcx, rates.vcy, rates.Dxx, rates.Dxy)
            drifts = (f,)
            if self.integrator.scheme.order >= 2:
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


def fields_to_state(grid: Grid, phi, theta, rng, time=0.0, step=0) -> State:
    """A :class:`State` at ``step`` from real fields ``phi`` ``(cell, ny, nx)``."""
    phih = grid.drop_nyquist(grid.rfft2(np.asarray(phi, dtype=grid.dtype)))
    return State(step=step, time=time, phih=phih, theta=np.asarray(theta, float), rng=rng)


@dataclass
class Relaxation:
    """The passive relaxation before time 0, in a form that can be checkpointed and
    continued bit for bit.

    ``state``: the relaxation's own state (its ``step`` counts relaxation steps; its
    generator is never drawn from), ``None`` when ``cells.relax = 0``, and then ``phi``
    holds the initial fields; ``rng``: the run's generator after placement (it draws
    the polarity angles next); ``theta``: the angles read from ``cells.file``, else
    ``None`` (drawn after relaxation)."""

    state: State | None
    rng: np.random.Generator
    theta: np.ndarray | None = None
    phi: np.ndarray | None = None


def initial_fields(scene, grid: Grid, rng) -> tuple[np.ndarray, np.ndarray | None]:
    """``(phi, theta)`` before relaxation: the configuration of ``[cells]``; ``theta``
    only for ``init = "file"`` (else ``None``). Draws the placement from ``rng``."""
    c = scene.cells
    if c.init == "random":
        d = c.min_distance or c.radius
        centres = initial.random_centres(c.count, scene.domain.size, d, rng)
        return initial.disc_fields(grid, centres, 0.5 * c.radius, scene.model.lam, c.profile,
                                   grid.dtype), None
    if c.init == "positions":
        radii = c.radii if c.radii else (0.5 * c.radius,)
        radii = radii * c.count if len(radii) == 1 else radii
        return initial.disc_fields(grid, c.positions, radii, scene.model.lam, c.profile,
                                   grid.dtype), None
    phi, theta, _ = initial.from_file(c.file, grid, c.count)
    return phi, theta


def start_relaxation(scene, grid: Grid) -> Relaxation:
    """Place the cells (generator seeded with ``scene.seed``) and set up the relaxation
    at its step 0."""
    rng = np.random.default_rng(scene.seed)
    phi, theta = initial_fields(scene, grid, rng)
    if scene.relax_steps <= 0:
        return Relaxation(None, rng, theta, phi)
    state = fields_to_state(grid, phi, np.zeros(scene.cells.count), np.random.default_rng(0))
    return Relaxation(state, rng, theta)


def relax(scene, phi, grid, steps: int, observers=(), state: State | None = None) -> np.ndarray:
    """Passive relaxation of ``phi`` for ``steps`` steps: the paper's route to confluence.

    ``state``: a relaxation state to continue instead (``phi`` is then ignored); it is
    advanced in place up to relaxation step ``steps``."""
    if state is None:
        if steps <= 0:
            return phi
        state = fields_to_state(grid, phi, np.zeros(scene.cells.count), np.random.default_rng(0))
    sim = Simulation(scene, grid=grid, passive=True)
    state = sim.run(state, steps - state.step, observers)
    return grid.irfft2(state.phih)


def initial_state(scene, sim: Simulation | None = None, relax_observers=(),
                  relaxation: Relaxation | None = None) -> tuple[Simulation, State]:
    """The state at time 0: initial fields, passive relaxation, random polarities.

    Random numbers come from one generator seeded with ``scene.seed``, drawn in the
    order placement, polarity angles, then the noise of the run. ``relaxation``: a
    relaxation to continue (from a checkpoint, or set up by :func:`start_relaxation`
    so that observers can see it); the result is the same bit for bit."""
    sim = sim or Simulation(scene)
    rel = relaxation if relaxation is not None else start_relaxation(scene, sim.grid)
    phi = relax(scene, rel.phi, sim.grid, scene.relax_steps, relax_observers, state=rel.state)
    theta = rel.theta
    if theta is None:
        theta = polarity.wrap(rel.rng.uniform(-np.pi, np.pi, scene.cells.count))
    return sim, sim.state_from_fields(phi, theta, rel.rng)
