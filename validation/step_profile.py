"""Where a step's time goes at one thread and at two: every call the windowed step
makes into compiled code (the fused numba kernels, FFTW's transforms) timed by
``cProfile``, grouped by function, in fresh processes.

    python validation/step_profile.py --csv validation/results/step_profile.csv
    python validation/step_profile.py --set model.velocity=local --set time.scheme=sbdf2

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


def profile_one(steps: int, threads: int, sets) -> dict:
    """``{function: ms per step}`` of the timed steps, and ``"step"``: wall ms/step."""
    import time

    import numpy as np

    import ab_step
    from spectralcells import scene as scene_mod
    from spectralcells.simulation import Simulation, fields_to_state

    ov = {"numerics.threads": threads, "numerics.dtype": "float64", "cells.relax": 0.0,
          "guards.every": 0, "guards.accuracy_every": 0, "numerics.window": 32.0,
          "time.dt": 1.0}
    ov.update(scene_mod.parse_override(s) for s in sets)
    scene = scene_mod.load(ab_step.ROOT / "runs" / "paper.toml", ov)
    sim = Simulation(scene)
    with np.load(ab_step.state_file("windows")) as f:
        state = fields_to_state(sim.cell_grid, f["phi"], f["theta"], np.random.default_rng(1))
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


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--threads", type=int, default=2, help="the count against one")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--top", type=int, default=15, help="rows printed")
    p.add_argument("--csv", help="write the rows (function, ms/step at each thread count)")
    p.add_argument("--one", type=int, help=argparse.SUPPRESS)   # internal: one process
    a = p.parse_args(argv)
    if a.one is not None:
        print(json.dumps(profile_one(a.steps, a.one, a.set)))
        return 0
    print(f"# load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs", flush=True)
    import ab_step
    ab_step.state_file("windows")   # made once here, before the timed processes
    res = {}
    for t in (1, a.threads):
        env = dict(os.environ, NUMBA_NUM_THREADS=str(t))
        if t == 1:
            env["OMP_NUM_THREADS"] = "1"
        out = subprocess.run([sys.executable, str(HERE), "--one", str(t), "--steps",
                              str(a.steps)] + [x for s in a.set for x in ("--set", s)],
                             env=env, capture_output=True, text=True, check=True)
        res[t] = json.loads(out.stdout.splitlines()[-1])
    one, many = res[1], res[a.threads]
    names = sorted((k for k in one if k != "step"), key=lambda k: -one[k])
    rows = [{"function": "whole step (wall)", "ms_1": f"{one['step']:.3f}",
             f"ms_{a.threads}": f"{many['step']:.3f}",
             "speedup": f"{one['step'] / many['step']:.2f}"}]
    for k in names:
        m1, mt = one[k], many.get(k, float("nan"))
        rows.append({"function": k, "ms_1": f"{m1:.3f}", f"ms_{a.threads}": f"{mt:.3f}",
                     "speedup": f"{m1 / mt:.2f}" if mt > 0 else ""})
    print(f"{'function':60s} {'ms, 1':>8s} {'ms, ' + str(a.threads):>8s} {'x':>6s}")
    for r in rows[:a.top + 1]:
        print(f"{r['function'][:60]:60s} {r['ms_1']:>8s} {r[f'ms_{a.threads}']:>8s} "
              f"{r['speedup']:>6s}")
    rest1 = one["step"] - sum(one[k] for k in names)
    restt = many["step"] - sum(many.get(k, 0.0) for k in names)
    print(f"{'the rest (Python, numpy, the profiler)':60s} {rest1:8.3f} {restt:8.3f}")
    if a.csv:
        rows.append({"function": "the rest (Python, numpy, the profiler)",
                     "ms_1": f"{rest1:.3f}", f"ms_{a.threads}": f"{restt:.3f}",
                     "speedup": f"{rest1 / restt:.2f}" if restt > 0 else ""})
        print(f"wrote {write_rows(a.csv, rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
