"""The accuracy guard: the time-stepping error measured on the run itself.

The stability guards (:mod:`spectralcells.guards`) stop a run that breaks; a run can
also stay in range and be wrong. The quickstart scene at ``time.dt = 2``, where its
relaxation passes the ringing check, ends with the mean area at 1.00 of ``pi R^2``
against 0.84 at ``dt = 0.5`` and ``max phi`` 1.40 against 1.25, and exits 0.

**Step doubling.** Every ``guards.accuracy_every`` steps (rounded up to a whole number
of output intervals, so that each check lands on a frame and is written there) the
guard copies the state and advances the copy twice from the same level: two steps of
``dt`` with the run's scheme and history (``A``), and one step of ``2 dt`` (``B``).
For a scheme of order ``p`` both are ``p``-th order over ``2 dt``, and ``A``'s error is
about ``|A - B| / (2^p - 1)`` (Richardson). The guard reports it per unit time,

    e = |phi_A - phi_B|_2 / |phi_A|_2 / (2^p - 1) / (2 dt),

a relative L2 error of ``phi`` (all cells together) per simulation time, which scales
like ``dt^p``; over a stretch ``T`` the run's error grows by about ``e T``. The step of
``2 dt`` of a two-level scheme reuses the run's level ``u^{n-1}``, one ``dt`` back, with
the variable-step coefficients for the step ratio 2 (:func:`doubled`), so ``B`` has
the scheme's order and no start-up step pollutes the estimate.

The copy gets its own simulations (layer buffers, FFT plans, velocity coupling and
windows are never shared with the run's), a generator of its own and no polarity
noise (the two paths must differ by the step alone), so the run's trajectory and
generator are untouched: a run is bit-identical with the guard on or off
(``tests/test_accuracy_guard.py``). Cost: three steps and evaluations per check (4.1
steps on the quickstart), 2 % at the default interval of 200 steps; memory: the
buffers of two more simulations (counted by the runner's memory check).

**Thresholds.** A check above ``guards.accuracy`` stops the run with exit status 1 (a
:class:`~spectralcells.guards.SimulationDiverged` of check ``"accuracy"``); the output
keeps the frames before it. The first measurement, at the start of a run (after the
first step for a two-level scheme), never stops it; it warns, with the measured error,
when ``time.dt`` lies beyond :data:`ACCURATE_DT`, the largest step the stability
study found accurate for the scheme (docs/reliability.md, Accuracy guard, has the table of estimates against true errors
that set both numbers).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import physics
from .guards import SimulationDiverged
from .simulation import Observer, Simulation, State
from .timestepping import History, IMEXScheme, Level

# The largest time.dt found accurate, by scheme, in the cell formulation: SBDF1's
# error against a converged run grows past dt = 1 (validation/STABILITY.md, Equal
# accuracy, and the accuracy guard's table in docs/reliability.md); SBDF2 is
# converged to 0.1 % in the mean speed up to dt = 1 and rings beyond; CNAB2 is stable
# to 0.75. The pointwise formulation has not been measured apart; its shipped sweep
# (runs/sweeps/zeta_line_local.toml) runs SBDF2 at 1, so it takes the same limits.
ACCURATE_DT = {"sbdf1": 1.0, "sbdf2": 1.0, "cnab2": 0.75}
# SBDF2 with numerics.stabiliser S: the largest dt whose error stays below the FD
# reference's, by formulation and S (validation/stabiliser.py, docs/numerics.md's
# table; the error grows with S). Below S = 0.5 the plain scheme's limit holds (at
# S = 0 it rings beyond dt = 1).
ACCURATE_DT_STABILISED = {("sbdf2", "local"): {0.5: 2.5, 1.0: 2.0, 2.0: 1.5},
                          ("sbdf2", "cell"): {0.5: 3.0, 1.0: 2.0, 2.0: 2.0}}


def accurate_dt(scene) -> float | None:
    """The largest accurate ``time.dt`` for the scene's scheme, formulation and
    stabiliser (``None``: not measured). A stabiliser between two measured ones takes
    the larger one's limit (the smaller step), one beyond the last measured the plain
    scheme's."""
    scheme, S = scene.time.scheme, scene.numerics.stabiliser
    table = ACCURATE_DT_STABILISED.get((scheme, scene.model.velocity), {})
    above = [s for s in table if s >= S]
    if S >= min(table, default=float("inf")) and above:
        return table[min(above)]
    return ACCURATE_DT.get(scheme)


def doubled(scheme: IMEXScheme, ratio: float = 2.0) -> IMEXScheme:
    """``scheme`` for a step ``ratio`` times the previous one (levels ``u^n``,
    ``u^{n-1}`` one old step apart): the variable-step coefficients, with the new step
    as the ``dt`` of the table. One-level schemes are their own doubled form.

    SBDF2: ``(1+2w)/(1+w) u^{n+1} - (1+w) u^n + w^2/(1+w) u^{n-1} = h (L u^{n+1}
    + (1+w) N^n - w N^{n-1})``; CNAB2: Adams-Bashforth weights ``(1 + w/2, -w/2)``."""
    if scheme.levels == 1 and scheme.order == 1:
        return scheme
    w = float(ratio)
    if scheme.name == "sbdf2":
        return IMEXScheme("sbdf2-doubled", a=((1 + 2 * w) / (1 + w), -(1 + w), w * w / (1 + w)),
                          b=(1 + w, -w), c=scheme.c, startup=scheme.startup)
    if scheme.name == "cnab2":
        return IMEXScheme("cnab2-doubled", a=scheme.a, b=(1 + w / 2, -w / 2), c=scheme.c,
                          startup=scheme.startup)
    raise ValueError(f"no variable-step form of scheme {scheme.name!r}")


def _copy(a):
    return None if a is None else np.array(a, copy=True)


def copy_state(state: State) -> State:
    """A deep copy of ``state`` that shares no array with it (the integrator advances
    spectra, stored levels and window origins in place), with a throwaway generator."""
    levels = [Level(_copy(lv.uh), _copy(lv.Nh), _copy(lv.vx), _copy(lv.vy))
              for lv in state.history.levels]
    return State(step=state.step, time=state.time, phih=_copy(state.phih),
                 theta=_copy(state.theta), rng=np.random.default_rng(0),
                 history=History(levels), theta_drift=_copy(state.theta_drift),
                 velocity=_copy(state.velocity), origin=_copy(state.origin))


def relative_l2(grid, phih_a, phih_b, origin_a=None, origin_b=None, box_shape=None):
    """``|phi_a - phi_b|_2 / |phi_a|_2`` over all cells, from half spectra on ``grid``
    (Parseval). With windows, ``b``'s fields are carried onto ``a``'s windows first
    (``origin_*``: ``(cell, 2)`` grid points ``(y, x)`` on a box of ``box_shape``)."""
    if origin_a is not None and not np.array_equal(origin_a, origin_b):
        ny, nx = box_shape
        s = np.asarray(origin_b, np.int64) - np.asarray(origin_a, np.int64)
        sy = physics.minimum_image(s[:, 0].astype(float), ny)
        sx = physics.minimum_image(s[:, 1].astype(float), nx)
        phih_b = phih_b * grid.shift_factors(sx * grid.h, sy * grid.h)
    d = phih_a - phih_b
    num = float(np.sum(grid.parseval(d, d)))
    den = float(np.sum(grid.parseval(phih_a, phih_a)))
    return math.sqrt(num / max(den, np.finfo(float).tiny))


class StepDoubling:
    """Measures the step error of ``sim``'s run from a state, without touching it.

    Two simulations of the scene without polarity noise on the run's box grid (its FFT
    plans keep no state between calls), one at ``dt`` with the run's scheme and one at
    ``2 dt`` (the :func:`doubled` scheme), built on the first measurement and kept:
    everything a step writes into is their own. Building them for every check instead
    would cost as much as six steps (quickstart: a check is then 9.5 steps, 3.5 kept)."""

    def __init__(self, sim: Simulation):
        scene = sim.scene
        m = scene.model
        quiet = replace(scene, model=replace(m, polarity=replace(m.polarity, D_pol=0.0)))
        dt = scene.time.dt
        self.dt = dt
        self.order = sim.integrator.scheme.order
        self.one = Simulation(quiet, grid=sim.grid)
        # the step of 2 dt from levels dt apart: the variable-step scheme, and the
        # cells' displacement extrapolated at that ratio (CellLayer.displacement)
        self.two = Simulation(replace(quiet, time=replace(quiet.time, dt=2 * dt)),
                              grid=sim.grid, scheme=doubled(sim.integrator.scheme), ratio=2.0)
        self.box_shape = sim.grid.shape

    def ready(self, state: State) -> bool:
        """Whether ``state`` holds every level the scheme steps from (a two-level
        scheme's first step is its one-level start-up)."""
        return len(state.history.levels) >= self.one.integrator.stored_levels

    def measure(self, state: State) -> float:
        """The error estimate ``e`` (relative L2 of ``phi`` per unit time, module doc)
        of the steps from ``state``."""
        a = copy_state(state)
        for _ in range(2):
            a = self.one.advance(a, self.one.evaluate(a))
        b = copy_state(state)
        b = self.two.advance(b, self.two.evaluate(b))
        diff = relative_l2(self.one.cell_grid, a.phih, b.phih, a.origin, b.origin,
                           self.box_shape)
        return diff / (2 ** self.order - 1) / (2 * self.dt)


class AccuracyGuard(Observer):
    """Step doubling every ``period`` steps of the run (module doc).

    ``threshold``: ``guards.accuracy`` (``None``: measure and record, never stop);
    ``accurate_dt``: the step beyond which the first measurement warns (through
    ``warn``, a callable taking one line); ``estimates``: ``{step: e}`` of every check
    so far, which the netCDF writer records (``step_error``) on the check's frame."""

    def __init__(self, period: int, threshold: float | None = None,
                 accurate_dt: float | None = None, warn=None):
        self.period = max(1, int(period))
        self.every = 1
        self.threshold = threshold
        self.accurate_dt = accurate_dt
        self.warn = warn
        self.doubling = None
        self.estimates: dict[int, float] = {}
        self.started = False

    @classmethod
    def from_scene(cls, scene, warn=None):
        """The guard of the scene's ``[guards]`` (``None`` when ``accuracy_every = 0``)."""
        g = scene.guards
        if g.accuracy_every <= 0:
            return None
        out = max(1, scene.output_every)
        period = out * max(1, math.ceil(g.accuracy_every / out))
        return cls(period, g.accuracy, accurate_dt(scene), warn)

    def start(self, sim, state, total_steps):
        self.doubling = None
        # the warning belongs to the start of a run, not to a resume of it
        self.started = state.step != 0

    def estimate_at(self, step: int) -> float:
        """The estimate of the check at ``step`` (NaN when none ran there)."""
        return self.estimates.get(step, math.nan)

    def __call__(self, frame):
        self.check(frame)

    def check(self, frame) -> None:
        """Measure on the guard's steps (once per step); raise
        :class:`SimulationDiverged` above the threshold."""
        step = frame.step
        periodic = step % self.period == 0
        first = not self.started
        if step in self.estimates or not (periodic or first):
            return
        if self.doubling is None:
            self.doubling = StepDoubling(frame.sim)
        if not self.doubling.ready(frame.state):
            return
        e = self.doubling.measure(frame.state)
        if periodic:
            self.estimates[step] = e
        s = frame.sim.scene
        dt = s.time.dt
        if first:
            self.started = True
            if self.accurate_dt is not None and dt > self.accurate_dt:
                over = (f", above guards.accuracy = {self.threshold:g}: the next check "
                        "stops the run unless it falls" if self.threshold is not None and e > self.threshold
                        else "")
                if self.warn is not None:
                    self.warn(f"time.dt = {dt:g} is beyond the largest accurate step of "
                              f"{s.time.scheme} ({self.accurate_dt:g}): the measured step error "
                              f"is {e:.2g} per unit time (relative L2 of phi, step doubling"
                              f"{over}); time.dt = {self.accurate_dt:g} is "
                              "accurate")
            return
        if self.threshold is not None and e > self.threshold:
            raise SimulationDiverged(
                f"check 'accuracy' failed: the step error measured by step doubling is "
                f"{e:.2g} per unit time (relative L2 of phi), above guards.accuracy = "
                f"{self.threshold:g}, at t = {frame.time:g} (run, step {step}): time.dt = "
                f"{dt:g} is too large for an accurate run of this scene; the error scales "
                f"like dt^{self.doubling.order}, so try time.dt = {dt / 2:g}, or raise "
                "guards.accuracy to accept it", check="accuracy", time=frame.time)
