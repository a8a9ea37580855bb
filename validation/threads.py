"""Two threads against one, and the paper's whole protocol, on a quiet machine.

1. **Scaling**: the paper scene's step (:mod:`ab_step`'s runs: 233 cells, float64, the
   bench's cached relaxed states, fresh processes) on the whole box and on windows of
   32, at one thread and at ``--threads`` (default 2) under each of numba's threading
   layers ``--layers`` (``omp``; ``omp-separate``: FFTW on its own OpenMP runtime;
   ``omp-libgomp``, ``omp-spin``, ``omp-passive``: OpenMP's threads spinning after each
   pass as GNU OpenMP does by default, for good, or not at all; ``workqueue``; ``--set``
   for the local formulation), alternated ``--runs``
   times so that a
   change of load hits all alike; prints the median ms/step per setting and the ratios.
   Meaningless on a machine whose cores are busy (a thread that waits for a descheduled
   one stalls the step: with ``omp`` on a loaded machine a kernel took 40-300 times its
   serial time, FFTW's threads 30 times): check ``uptime`` first.
2. **Protocol** (``--protocol``): ``spectralcells run runs/paper.toml`` in full
   (relaxation 2000 + 30000 time units, 233 cells, per-cell series written, ``phi``
   frames off unless ``--fields``) at the fastest settings whose error is below the FD
   reference's (``validation/results/throughput_windows.csv``, ``bench_local_quick.csv``):

   - ``local``: ``model.velocity = "local"``, SBDF2, ``dt = 2.5``, stabiliser 0.5,
     windows of 32 (error 3.37e-2 against the FD reference's 4.4e-2,
     ``results/stabiliser_dt2.5.csv``; at ``dt = 3``, 4.59e-2, above it);
   - ``cell``: the default formulation, SBDF1, ``dt = 1``, windows of 32 (3.36e-2; at
     ``dt = 1.25``, 3.77e-2, the accuracy guard warns that the step is beyond SBDF1's
     largest accurate one);
   - ``cell-stabilised``: the same with SBDF2, stabiliser 0.5, ``dt = 2`` (error
     3.66e-2 against the FD reference's 8.11e-2 in ``results/throughput_stabilised.csv``).
     It does not hold on the protocol: the spike check stops it at t = 3446 in float64
     and t = 732 in float32 (``--set numerics.dtype=float32``), and at ``dt = 2.5`` at
     t = 180-300; it is kept as the reproducer of that stop. A run a guard stops is
     reported, not timed.
   - ``cell-sbdf1-stabilised``: rigid cells, SBDF1 with the stabiliser 0.5 at ``dt =
     2`` after a relaxation at ``dt = 1`` (``cells.relax_dt``), on windows of 36
     (``results/throughput_stabilised_w36.csv`` has its error). Without the stabiliser
     SBDF1 at ``dt = 2`` rings (the ringing check, t = 200); with it the step holds the
     protocol, but the paper scene's cells outgrow windows of 32 (the window check at
     t = 19070), as they did once at ``dt = 1`` (t = 27960).

   ``--set`` overrides apply to the protocol too (``--set numerics.dtype=float32``).

   Prints the wall seconds of each run.

FFTW plans are measured afresh into a throw-away wisdom file (the cached one may hold
plans measured while the machine was busy), unless ``--keep-wisdom``; the relaxed
states still come from ``~/.cache/spectralcells`` (``spectralcells bench`` builds them).

    python validation/threads.py                      # scaling, box and windows
    python validation/threads.py --protocol local     # whole protocol, two threads
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE.parent))

import ab_step  # noqa: E402
from _common import append_row  # noqa: E402

PROTOCOLS = {
    "local": {"model.velocity": "local", "time.scheme": "sbdf2", "time.dt": 2.5,
              "numerics.stabiliser": 0.5, "numerics.window": 32.0},
    "cell": {"time.scheme": "sbdf1", "time.dt": 1.0, "numerics.window": 32.0},
    "cell-stabilised": {"time.scheme": "sbdf2", "time.dt": 2.0, "numerics.stabiliser": 0.5,
                        "numerics.window": 32.0},
    "cell-sbdf1-stabilised": {"time.scheme": "sbdf1", "time.dt": 2.0,
                              "numerics.stabiliser": 0.5, "cells.relax_dt": 1.0,
                              "numerics.window": 36.0},
}


# the OpenMP waiting of each ``omp`` variant: (GOMP_SPINCOUNT, OMP_WAIT_POLICY); None:
# the package's default (spectralcells/__init__.py: a spin count of 10000)
WAIT = {"": (None, None), "libgomp": ("300000", None), "spin": (None, "ACTIVE"),
        "passive": (None, "PASSIVE"), "separate": (None, None)}


def _put(values):
    """``os.environ`` updated with ``values``, a ``None`` removing its variable."""
    for k, v in values.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def _with_layer(layer, fn, *args):
    """``fn(*args)`` under numba's threading layer ``layer``: ``omp`` (the package's
    setting: FFTW and numba on one OpenMP runtime, its threads spinning 100000 times
    after each parallel region), ``omp-separate`` (FFTW on pyFFTW's own copy of the
    runtime, ``SPECTRALCELLS_SHARED_OPENMP=0``, with the short spin that two runtimes
    need), ``omp-libgomp`` (GNU OpenMP's own default, 300000 spins), ``omp-spin``
    (spinning for good, ``OMP_WAIT_POLICY=ACTIVE``), ``omp-passive`` (sleeping at once,
    ``PASSIVE``), ``workqueue``."""
    name, _, wait = layer.partition("-")
    spin, policy = WAIT[wait]
    env = {"NUMBA_THREADING_LAYER": name, "GOMP_SPINCOUNT": spin, "OMP_WAIT_POLICY": policy,
           "SPECTRALCELLS_SHARED_OPENMP": "0" if wait == "separate" else None}
    old = {k: os.environ.get(k) for k in env}
    try:
        _put(env)
        return fn(*args)
    finally:
        _put(old)


def _append(csv_path, row):
    if csv_path is not None:
        append_row(csv_path, row)


def scaling(tree, geometries, threads, runs, steps, layers, csv_path=None, sets=(), label=""):
    for geometry in geometries:
        configs = [(1, None)] + [(threads, layer) for layer in layers]
        ms = {c: [] for c in configs}
        for r in range(runs):
            for t, layer in configs:
                args = (tree, geometry, steps, t, sets)
                m = (ab_step.run_one(*args) if layer is None
                     else _with_layer(layer, ab_step.run_one, *args))
                ms[(t, layer)].append(m)
                print(f"{geometry} run {r + 1}, {t} thread(s)"
                      f"{'' if layer is None else ', ' + layer}: {m:.2f} ms/step", flush=True)
        one = np.median(ms[(1, None)])
        for t, layer in configs[1:]:
            many = np.median(ms[(t, layer)])
            print(f"{geometry}: 1 thread {one:.2f} ms/step, {t} threads ({layer}) "
                  f"{many:.2f} ms/step (medians of {runs}): {one / many:.2f}x", flush=True)
            _append(csv_path, {"case": geometry + label, "layer": layer, "threads": t,
                               "ms_step_1": f"{one:.3g}", "ms_step_T": f"{many:.3g}",
                               "speedup": f"{one / many:.3g}", "runs": runs,
                               "wall_s": "", "units_per_s": "",
                               "load": f"{os.getloadavg()[0]:.2f}"})


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return f'"{v}"' if isinstance(v, str) else f"{v:g}" if isinstance(v, float) else str(v)


def protocol(tree, name, threads, fields, duration=None, relax=None, csv_path=None,
             label="", extra=()):
    sets = dict(PROTOCOLS[name], **{"numerics.threads": threads})
    if not fields:
        sets["output.fields"] = False
    if duration is not None:
        sets["time.duration"] = duration
    if relax is not None:
        sets["cells.relax"] = relax
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "spectralcells", "run", str(ROOT / "runs" / "paper.toml"),
               "--out", str(Path(tmp) / "paper.nc"), "--no-progress", "--no-png"]
        for k, v in sets.items():
            cmd += ["--set", f"{k}={_toml(v)}"]
        for kv in extra:
            cmd += ["--set", kv]
        env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()),
                   NUMBA_NUM_THREADS=str(threads))
        print(" ".join(cmd), flush=True)
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, env=env).returncode
        wall = time.perf_counter() - t0
    if rc:
        # a guard's stop (exit 1, its message printed above) is a result, not a timing
        print(f"protocol {name}, {threads} thread(s): stopped with exit status {rc} after "
              f"{wall:.1f} s; not timed", flush=True)
        return
    total = (30000.0 if duration is None else duration) + (2000.0 if relax is None else relax)
    print(f"protocol {name}, {threads} thread(s): {wall:.1f} s wall for {total:g} time "
          f"units ({total / wall:.0f} per second)", flush=True)
    _append(csv_path, {"case": f"protocol {name}{label}", "layer": os.environ.get(
        "NUMBA_THREADING_LAYER", ""), "threads": threads, "ms_step_1": "", "ms_step_T": "",
        "speedup": "", "runs": 1, "wall_s": f"{wall:.1f}", "units_per_s": f"{total / wall:.0f}",
        "load": f"{os.getloadavg()[0]:.2f}"})


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tree", default=str(ROOT), help="source tree (default: this one)")
    p.add_argument("--threads", type=int, default=2, help="the count against one")
    p.add_argument("--runs", type=int, default=5, help="alternations per geometry")
    p.add_argument("--steps", type=int, default=40, help="timed steps per run")
    p.add_argument("--geometry", nargs="+", default=["box", "windows"],
                   choices=["box", "windows"])
    p.add_argument("--protocol", choices=sorted(PROTOCOLS), nargs="+",
                   help="time the whole protocol at these settings instead")
    p.add_argument("--fields", action="store_true", help="with --protocol: write phi too")
    p.add_argument("--duration", type=float, help="with --protocol: a shorter active phase")
    p.add_argument("--relax", type=float, help="with --protocol: a shorter relaxation")
    p.add_argument("--layers", nargs="+", default=["omp", "omp-libgomp", "omp-passive",
                                                   "workqueue"],
                   choices=["omp", "omp-separate", "omp-libgomp", "omp-spin", "omp-passive",
                            "workqueue"],
                   help="numba threading layers to time the thread count under "
                        "(NUMBA_THREADING_LAYER; the omp variants differ in how OpenMP's "
                        "threads wait; default: omp omp-libgomp omp-passive workqueue)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scene override of every run (scaling and protocol), e.g. "
                        "model.velocity=local (repeatable)")
    p.add_argument("--label", default="",
                   help="appended to the case name in the CSV (e.g. ', local')")
    p.add_argument("--csv", help="append the results to this CSV (one row per setting)")
    p.add_argument("--keep-wisdom", action="store_true",
                   help="plan with the cached FFTW wisdom instead of a fresh one")
    args = p.parse_args(argv)
    print(f"# load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs", flush=True)
    if not args.keep_wisdom and not os.environ.get("SPECTRALCELLS_CACHE"):
        # grid.wisdom_path reads XDG_CACHE_HOME, ab_step.cache_dir (the states) does not
        os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="threads-wisdom-")
    if args.protocol:
        for name in args.protocol:
            protocol(args.tree, name, args.threads, args.fields, args.duration, args.relax,
                     args.csv, args.label, args.set)
        return 0
    scaling(args.tree, args.geometry, args.threads, args.runs, args.steps, args.layers,
            args.csv, args.set, args.label)
    return 0


if __name__ == "__main__":
    sys.exit(main())
