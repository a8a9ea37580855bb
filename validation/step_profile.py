"""Where a step's time goes at one thread and at two: every call the windowed step
makes into compiled code (the fused numba kernels, FFTW's transforms) timed by
``cProfile``, grouped by function, in fresh processes.

    python validation/step_profile.py --csv validation/results/step_profile.csv
    python validation/step_profile.py --set model.velocity=local --set time.scheme=sbdf2
    python validation/step_profile.py --ckpt RUN.ckpt.npz --threads 2   # a sweep's run

The paper scene on windows of 32 (:mod:`ab_step`'s state: 233 cells relaxed for 100
time units, float64, ``dt = 1``) for ``--steps`` steps after three warm-up steps, once
per thread count. ``ms/step`` per function is its total time over the steps; a
function whose time does not fall at two threads is serial work, and the sum of those
is what bounds the two-thread speed-up (Amdahl). The profiler's own overhead (a few
microseconds a call, about a thousand calls a step) inflates the Python rows, not the
compiled ones. Meaningless on a busy machine: check ``uptime`` first.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parent))

from _common import RESULTS, write_rows  # noqa: E402


def profile_one(steps: int, threads: int, sets, geometry: str = "windows",
                ckpt: str | None = None) -> dict:
    """``{function: ms per step}`` of the timed steps, and ``"step"``: wall ms/step.
    ``ckpt``: a run's checkpoint, stepped at its own scene (``sets`` on top), instead of
    the paper scene's state."""
    import time

    import numpy as np

    import ab_step
    from spectralcells import scene as scene_mod
    from spectralcells.simulation import Simulation, fields_to_state

    if ckpt is not None:
        from spectralcells import checkpoint as ck

        saved = ck.load(ckpt)
        ov = {"numerics.threads": threads, "guards.every": 0, "guards.accuracy_every": 0}
        ov.update(scene_mod.parse_override(s) for s in sets)
        sim = Simulation(scene_mod.loads(saved.scene_toml, ov))
        state = saved.state
    else:
        ov = {"numerics.threads": threads, "numerics.dtype": "float64", "cells.relax": 0.0,
              "guards.every": 0, "guards.accuracy_every": 0,
              "numerics.window": 32.0 if geometry == "windows" else 0.0, "time.dt": 1.0}
        ov.update(scene_mod.parse_override(s) for s in sets)
        scene = scene_mod.load(ab_step.ROOT / "runs" / "paper.toml", ov)
        sim = Simulation(scene)
        with np.load(ab_step.state_file(geometry)) as f:
            state = fields_to_state(sim.cell_grid, f["phi"], f["theta"],
                                    np.random.default_rng(1))
            if geometry == "windows":
                state.origin = f["origin"].copy()
    for _ in range(3):
        state = sim.advance(state, sim.evaluate(state))
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    for _ in range(steps):
        state = sim.advance(state, sim.evaluate(state))
    prof.disable()
    wall = time.perf_counter() - t0
    out = {"step": 1e3 * wall / steps}
    for (path, line, name), (_, ncalls, tottime, _, _) in pstats.Stats(prof).stats.items():
        out_key = key(path, name)
        out[out_key] = out.get(out_key, 0.0) + 1e3 * tottime / steps
    return out


# the passes of their own that several threads run for a sum over cells, and the pass
# that one thread does each of them in (spectralcells.kernels.Kernels)
INSIDE_AT_ONE = {"kernels:cover": "kernels:local_rate",
                 "kernels:stress": "kernels:prepare_spectra",
                 "kernels:sum": "the step's update"}


def key(path: str, name: str) -> str:
    """A function's row: ``module:function``, a kernel's parallel compilation under its
    serial name (``kernels:_local_rate_parallel`` and ``kernels:_cell_sums_bands`` are
    ``kernels:local_rate`` and ``kernels:cell_sums``). FFTW's transforms (compiled
    Cython, which the profiler does not see) count in the Python function that calls
    them (``model:_fields``: the inverse ones, ``model:_forward``: the forward)."""
    if path == "~":
        return name.strip("<>").replace("built-in method ", "")
    if Path(path).stem == "kernels":
        for suffix in ("_parallel", "_rows", "_bands"):
            if name.startswith("_") and name.endswith(suffix):
                name = name[1:-len(suffix)]
    return f"{Path(path).stem}:{name}"


def profile_rows(one: dict, many: dict, threads: int) -> list[dict]:
    """The table's rows from two profiles (``{function: ms per step}``, ``"step"`` the
    wall time): the whole step, every function of either profile by its larger time,
    and what neither attributes. At ``threads`` some sums over cells run as passes of
    their own (:data:`INSIDE_AT_ONE`) that one thread does inside another pass, so they
    are in the second profile only."""
    names = sorted((k for k in set(one) | set(many) if k != "step"),
                   key=lambda k: -max(one.get(k, 0.0), many.get(k, 0.0)))
    col = f"ms_{threads}"

    def row(name, m1, mt):
        return {"function": name, "ms_1": f"{m1:.3f}", col: f"{mt:.3f}",
                "speedup": f"{m1 / mt:.2f}" if m1 > 0 and mt > 0 else ""}

    rows = [row("whole step (wall)", one["step"], many["step"])]
    for k in names:
        name = k if k not in INSIDE_AT_ONE else f"{k} (one thread: inside {INSIDE_AT_ONE[k]})"
        rows.append(row(name, one.get(k, 0.0), many.get(k, 0.0)))
    rest = row("the rest (Python, numpy, the profiler)",
               one["step"] - sum(one.get(k, 0.0) for k in names),
               many["step"] - sum(many.get(k, 0.0) for k in names))
    rest["speedup"] = ""
    return rows + [rest]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--threads", type=int, default=2, help="the count against one")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--geometry", choices=("windows", "box"), default="windows",
                   help="windows of 32 or the whole box")
    p.add_argument("--top", type=int, default=15, help="rows printed")
    p.add_argument("--csv", help="write the rows (function, ms/step at each thread count)")
    p.add_argument("--ckpt", help="profile this run's checkpoint at its own scene (a "
                                  "sweep's settings) instead of the paper scene")
    p.add_argument("--one", type=int, help=argparse.SUPPRESS)   # internal: one process
    a = p.parse_args(argv)
    if a.one is not None:
        print(json.dumps(profile_one(a.steps, a.one, a.set, a.geometry, a.ckpt)))
        return 0
    print(f"# load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs", flush=True)
    import ab_step
    if a.ckpt is None:
        ab_step.state_file(a.geometry)   # made once here, before the timed processes
    res = {}
    for t in (1, a.threads):
        env = dict(os.environ, NUMBA_NUM_THREADS=str(t))
        if t == 1:
            env["OMP_NUM_THREADS"] = "1"
        out = subprocess.run([sys.executable, str(HERE), "--one", str(t), "--steps",
                              str(a.steps), "--geometry", a.geometry]
                             + [x for s in a.set for x in ("--set", s)]
                             + (["--ckpt", a.ckpt] if a.ckpt else []),
                             env=env, capture_output=True, text=True, check=True)
        res[t] = json.loads(out.stdout.splitlines()[-1])
    one, many = res[1], res[a.threads]
    rows = profile_rows(one, many, a.threads)
    print(f"{'function':60s} {'ms, 1':>8s} {'ms, ' + str(a.threads):>8s} {'x':>6s}")
    for r in rows[:a.top + 1]:
        print(f"{r['function'][:60]:60s} {r['ms_1']:>8s} {r[f'ms_{a.threads}']:>8s} "
              f"{r['speedup']:>6s}")
    rest = rows[-1]
    print(f"{rest['function']:60s} {rest['ms_1']:>8s} {rest[f'ms_{a.threads}']:>8s}")
    if a.csv:
        print(f"wrote {write_rows(a.csv, rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
