"""Alternated A/B timing of the paper scene's step between two source trees.

Each run is a fresh process with one tree on ``PYTHONPATH``: the paper scene
(``runs/paper.toml``, one FFTW thread, float64) from the relaxed state that
``spectralcells bench`` caches (233 cells, 100 time units of relaxation; on the box or
on windows of 32), three warm-up steps, then ``--steps`` timed steps (evaluation and
advance, as :meth:`Simulation.run` does them); a run reports its median step. Runs
alternate A, B, A, B, ... so that a change in the machine's load hits both alike; the
result is the median of the run medians per tree.

    python validation/ab_step.py OLD_TREE NEW_TREE --runs 5 --geometry box windows
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE.parent))


def cache_dir() -> Path:
    base = os.environ.get("SPECTRALCELLS_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache")
    return Path(base) / "spectralcells"


def state_file(geometry: str) -> Path:
    """The cached relaxed state the timings start from (233 cells relaxed for 100 time
    units, on the box or on windows of 32), made by ``spectralcells.bench`` of the tree
    running this script when it is not there yet (a fresh machine), so that the timed
    runs, of whatever tree, only read it."""
    from spectralcells import bench

    name = "bench-233cells-108L-relax100-seed0" + ("-window32" if geometry == "windows"
                                                    else "")
    path = cache_dir() / f"{name}.npz"
    if not path.is_file():
        if geometry == "windows":
            bench.relaxed_windows(233, 108.0, 100.0, 32.0)
        else:
            bench.relaxed_fields(233, 108.0, 100.0)
    return path


def one_run(geometry: str, steps: int, threads: int = 1, sets=(), clock="wall") -> list[float]:
    """Seconds per step of ``steps`` timed steps in this process, on ``threads``
    threads (FFTW's and the fused kernels'); ``sets``: further ``KEY=VALUE``
    overrides of the scene (``model.velocity=local``). ``clock="cpu"``: the process's
    CPU seconds instead of wall seconds (one thread on a busy machine: time spent
    waiting for a core does not count)."""
    from spectralcells import scene as scene_mod
    from spectralcells.simulation import Simulation, fields_to_state

    ov = {"numerics.threads": threads, "numerics.dtype": "float64", "cells.relax": 0.0,
          "guards.every": 0, "guards.accuracy_every": 0}
    if geometry == "windows":
        ov["numerics.window"] = 32.0
    ov.update(scene_mod.parse_override(s) for s in sets)
    scene = scene_mod.load(ROOT / "runs" / "paper.toml", ov)
    sim = Simulation(scene)
    rng = np.random.default_rng(1)
    if geometry == "windows":
        with np.load(state_file("windows")) as f:
            state = fields_to_state(sim.cell_grid, f["phi"], f["theta"], rng)
            state.origin = f["origin"].copy()
    else:
        with np.load(state_file("box")) as f:
            state = sim.state_from_fields(f["phi"], f["theta"], rng)
    now = time.process_time if clock == "cpu" else time.perf_counter
    times = []
    for k in range(3 + steps):
        t0 = now()
        state = sim.advance(state, sim.evaluate(state))
        if k >= 3:
            times.append(now() - t0)
    if not np.all(np.isfinite(state.phih)):
        raise RuntimeError("the timed run diverged")
    return times


def run_one(tree, geometry: str, steps: int, threads: int = 1, sets=(), clock="wall") -> float:
    """Median milliseconds per step of :func:`one_run` in a fresh process on ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()),
               NUMBA_NUM_THREADS=str(threads))
    if threads == 1:
        # BLAS on one thread too; at more threads the environment stays the user's: an
        # OMP_NUM_THREADS = 1 there changes how the OpenMP runtimes' threads wait, and with
        # it the timing (docs/performance.md, "Threads")
        env["OMP_NUM_THREADS"] = "1"
    out = subprocess.run([sys.executable, str(HERE), "--one", geometry, "--steps",
                          str(steps), "--threads", str(threads), "--clock", clock]
                         + [a for s in sets for a in ("--set", s)], env=env,
                         capture_output=True, text=True, check=True)
    return 1e3 * float(np.median(json.loads(out.stdout.splitlines()[-1])))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("trees", nargs="*", help="two source trees, A then B")
    p.add_argument("--runs", type=int, default=5, help="alternations (runs per tree)")
    p.add_argument("--steps", type=int, default=20, help="timed steps per run")
    p.add_argument("--geometry", nargs="+", default=["box", "windows"],
                   choices=["box", "windows"])
    p.add_argument("--threads", type=int, default=1,
                   help="threads of both trees' runs (numerics.threads; default 1)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a further scene override of both trees' runs, e.g. "
                        "model.velocity=local (repeatable)")
    p.add_argument("--clock", choices=["wall", "cpu"], default="wall",
                   help="time steps by wall seconds or by the process's CPU seconds "
                        "(one thread on a busy machine)")
    p.add_argument("--csv", help="append one row per geometry to this CSV")
    p.add_argument("--label", default="", help="appended to the case name in the CSV")
    p.add_argument("--one", choices=["box", "windows"], help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.one:
        print(json.dumps(one_run(args.one, args.steps, args.threads, args.set,
                                 args.clock)))
        return 0
    if len(args.trees) != 2:
        p.error("give two source trees")
    for geometry in args.geometry:
        state_file(geometry)    # made once here, not by the first timed run
        medians = {t: [] for t in args.trees}
        for r in range(args.runs):
            for tree in args.trees:
                med = run_one(tree, geometry, args.steps, args.threads, args.set,
                              args.clock)
                medians[tree].append(med)
                print(f"{geometry} run {r + 1} {tree}: {med:.2f} ms/step", flush=True)
        for tree, ms in medians.items():
            print(f"{geometry} {tree}: median {np.median(ms):.2f} ms/step over "
                  f"{len(ms)} runs ({', '.join(f'{m:.2f}' for m in ms)})")
        if args.csv:
            from _common import append_row

            a, b = args.trees
            append_row(args.csv, {
                "case": geometry + args.label, "tree_a": _name(a), "tree_b": _name(b),
                "ms_a": f"{np.median(medians[a]):.3g}", "ms_b": f"{np.median(medians[b]):.3g}",
                "runs": args.runs, "steps": args.steps, "threads": args.threads,
                "clock": args.clock, "load": f"{os.getloadavg()[0]:.2f}"})
    return 0


def _name(tree) -> str:
    """A source tree by its commit (``git rev-parse --short HEAD``), else its path."""
    try:
        out = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return str(tree)


if __name__ == "__main__":
    sys.exit(main())
