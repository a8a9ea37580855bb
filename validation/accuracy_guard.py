"""The accuracy guard's step-error estimate against the true error (issue 14).

    python validation/accuracy_guard.py            # results/accuracy_guard.csv (minutes)
    python validation/accuracy_guard.py --quick    # quickstart only, T = 10
    python validation/accuracy_guard.py --calibrate  # the shipped scenes' largest estimates

For each scene (``runs/quickstart.toml``; ``runs/paper.toml`` on windows of 32 with the
relaxation shortened to 200; ``--schemes sbdf2`` adds SBDF2, as in the table) the layer is relaxed once at ``dt = 0.25``; from that
state each ``dt`` of 0.25, 0.5, 1, 1.5, 2 runs ``T`` time units with the scene's scheme,
the stability guards and the accuracy guard measuring every ``CHECK`` time units
(its threshold off). The polarity noise is off, so that the runs at different ``dt``
follow one trajectory. The true error is the relative L2 of ``phi`` (all cells, on the
box) at ``T`` against SBDF2 at ``dt = 0.25 / 8`` from the same state; the estimated
error over the stretch is the guard's mean estimate (per unit time) times ``T``.

``--calibrate`` prints, for the quickstart and the sweeps' most active points (reduced,
and the full ``zeta_line`` at ``dt = 1``; 300 time units after their relaxation, with
noise), the median and largest estimate of the guard measuring every 5 time units:
what ``guards.accuracy`` must stay above (docs/reliability.md, Accuracy guard).
``--scenes zeta_line`` adds ``zeta = 0.06`` of ``runs/sweeps/zeta_line.toml`` on the
quarter box to the table's scenes.

Columns: scene, scheme, dt, T, checks, estimate (mean, per unit time), estimate_max,
estimated (over ``T``), true (over ``T``), ratio (estimated / true), status (``ok`` or
the guard that stopped the run), mean_area (of ``pi R^2``) and phi_max at ``T``.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _common import RESULTS, write_rows  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DTS = (0.25, 0.5, 1.0, 1.5, 2.0)
REF_DT = 0.25 / 8
CHECK = 2.0          # time units between the guard's measurements here
SCENES = {
    "quickstart": ("runs/quickstart.toml", {}),
    "paper": ("runs/paper.toml", {"numerics.window": 32, "cells.relax": 200}),
    # the strongest activity of runs/sweeps/zeta_line.toml on the quarter box
    "zeta_line": ("runs/quickstart.toml", {"model.alpha": 0.01, "model.omega": 0.01,
                                           "model.zeta": 0.06, "model.polarity.J_pol": 0.12,
                                           "model.polarity.mode": "shape"}),
}


def scene_for(path, overrides, dt, scheme=None, duration=None):
    from spectralcells import scene as S

    s = S.load(ROOT / path, {**overrides, "model.polarity.D_pol": 0.0,
                             "numerics.planner": "estimate", "numerics.wisdom": False})
    t = {"dt": dt, "duration": duration or s.time.duration}
    if scheme:
        t["scheme"] = scheme
    # no validation: T need not be a multiple of the output interval here
    from dataclasses import replace
    return replace(s, time=replace(s.time, **t))


def relaxed(path, overrides):
    """``(phi, theta)`` at the run's t = 0 on the box, relaxed at ``dt = 0.25``."""
    from spectralcells.simulation import initial_state

    s = scene_for(path, overrides, 0.25)
    sim, st = initial_state(s)
    return sim.phi_on_box(st), st.theta.copy()


def run(scene, phi0, theta0, T, accuracy=True):
    """``(phi at T on the box or None, estimates, status, wall)``."""
    from spectralcells.accuracy import AccuracyGuard
    from spectralcells.guards import DivergenceGuard, SimulationDiverged
    from spectralcells.simulation import Simulation

    sim = Simulation(scene)
    st = sim.state_from_fields(phi0, theta0, np.random.default_rng(0))
    dt = scene.time.dt
    obs = [DivergenceGuard.from_scene(scene)]
    acc = None
    if accuracy:
        acc = AccuracyGuard(max(1, round(CHECK / dt)))
        obs.append(acc)
    steps = round(T / dt)
    t0 = time.perf_counter()
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            st = sim.run(st, steps, obs)
    except SimulationDiverged as exc:
        return None, acc.estimates if acc else {}, exc.check, time.perf_counter() - t0
    wall = time.perf_counter() - t0
    return sim.phi_on_box(st), acc.estimates if acc else {}, "ok", wall


# (file, reduced, point): the sweeps' points with the strongest activity
CALIBRATION = [
    ("runs/sweeps/fig2c_shape.toml", True, {"model.alpha": 0.09, "model.zeta": 0.06}),
    ("runs/sweeps/fig2d_velocity.toml", True, {"model.alpha": 0.12, "model.zeta": 0.06}),
    ("runs/sweeps/zeta_line.toml", True, {"model.zeta": 0.06}),
    ("runs/sweeps/zeta_line.toml", False, {"model.zeta": 0.04, "seed": 1}),   # dt = 1
]


def calibrate(T=300.0):
    """Median and largest estimate of the shipped scenes and the sweeps' most active
    points (printed)."""
    from dataclasses import replace

    from spectralcells import scene as S
    from spectralcells import sweep as SW
    from spectralcells.accuracy import AccuracyGuard
    from spectralcells.guards import DivergenceGuard, SimulationDiverged
    from spectralcells.simulation import initial_state

    scenes = [(f, S.load(ROOT / f)) for f in ("runs/quickstart.toml",)]
    for f, reduced, want in CALIBRATION:
        sw = SW.load(ROOT / f, reduced=reduced)
        scenes += [(f"{f} {p}", sw.scene(p)) for p in sw.points()
                   if all(p.get(k) == v for k, v in want.items())]
    for label, s in scenes:
        s = replace(s, numerics=replace(s.numerics, planner="estimate", wisdom=False),
                    time=replace(s.time, duration=T))
        sim, st = initial_state(s)
        g = AccuracyGuard(max(1, round(5 / s.time.dt)))
        status = "ok"
        try:
            sim.run(st, round(T / s.time.dt), [g, DivergenceGuard.from_scene(s)])
        except SimulationDiverged as exc:
            status = exc.check
        e = np.array([v for k, v in g.estimates.items() if k > 0])
        print(f"{label}: dt = {s.time.dt:g} {s.time.scheme}: median {np.median(e):.3g}, "
              f"max {e.max():.3g} ({status})", flush=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="quickstart only, T = 10")
    p.add_argument("--T", type=float, default=40.0, help="stretch, time units (default 40)")
    p.add_argument("--schemes", default="", help="schemes to add to the scene's own, "
                   "comma-separated (e.g. sbdf2)")
    p.add_argument("--scenes", default="quickstart,paper",
                   help="of quickstart, paper, zeta_line (comma-separated)")
    p.add_argument("--csv", default=str(RESULTS / "accuracy_guard.csv"))
    p.add_argument("--calibrate", action="store_true",
                   help="print the shipped scenes' largest estimates instead")
    a = p.parse_args(argv)
    if a.calibrate:
        return calibrate()
    T = 10.0 if a.quick else a.T
    names = ["quickstart"] if a.quick else a.scenes.split(",")
    rows = []
    for name in names:
        path, over = SCENES[name]
        phi0, theta0 = relaxed(path, over)
        ref, _, status, wall = run(scene_for(path, over, REF_DT, "sbdf2"), phi0, theta0, T,
                                   accuracy=False)
        print(f"{name}: reference SBDF2 dt = {REF_DT:g} over {T:g}: {status}, {wall:.0f} s",
              flush=True)
        base = scene_for(path, over, 0.5)
        R = base.cells.radius
        for scheme in [base.time.scheme] + [s for s in a.schemes.split(",") if s]:
            for dt in DTS:
                s = scene_for(path, over, dt, scheme)
                phi, est, status, wall = run(s, phi0, theta0, T)
                e = np.array([v for k, v in sorted(est.items()) if k * dt < T])
                mean = float(e.mean()) if e.size else math.nan
                true = (float(np.linalg.norm(phi - ref) / np.linalg.norm(ref))
                        if phi is not None else math.nan)
                area = (float(np.mean(np.sum(phi * phi, axis=(1, 2))) * s.domain.spacing ** 2
                              / (math.pi * R * R)) if phi is not None else math.nan)
                rows.append(dict(scene=name, scheme=scheme, dt=dt, T=T, checks=e.size,
                                 estimate=mean, estimate_max=float(e.max()) if e.size else math.nan,
                                 estimated=mean * T, true=true, ratio=mean * T / true,
                                 status=status, mean_area=area,
                                 phi_max=float(phi.max()) if phi is not None else math.nan))
                r = rows[-1]
                print(f"  {scheme} dt = {dt:g}: estimate {mean:.3g}/time (max "
                      f"{r['estimate_max']:.3g}), over T {mean * T:.3g}, true {true:.3g}, "
                      f"{status}, {wall:.0f} s", flush=True)
    print(f"wrote {write_rows(a.csv, rows)}")


if __name__ == "__main__":
    main()
