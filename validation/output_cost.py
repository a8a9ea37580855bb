"""What a run's output costs beside its steps: the netCDF writer's time per frame (the
guards' check of each written frame, the free energy, the contact record, the netCDF
calls), against the steps, alternated between source trees.

Each run is a fresh process with one tree on ``PYTHONPATH``: the diagrams' scene
(``runs/paper.toml`` with the settings of ``runs/sweeps/fig2c_local.toml``: 233 cells
on windows of 32, the local formulation, SBDF2 at ``dt = 1``, a frame every 10 steps
with its contact record, float32) from a relaxation of 50 time units, for
``--duration`` time units. It reports the process's CPU seconds per step (so that
time spent waiting for a core on a busy machine does not count) and the writer's CPU
milliseconds per frame: every call of ``NetCDFWriter.__call__``, ``flush`` and
``finish``. Runs alternate A, B, A, B, ...; the summary is the median over runs.

    python validation/output_cost.py OLD_TREE NEW_TREE --runs 5 --labels old new \
        --csv validation/results/output_cost.csv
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

SCENE = {"domain.size": [108, 108], "cells.count": 233, "cells.relax": 50.0,
         "time.dt": 1.0, "time.output_interval": 10, "output.field_every": 1000,
         "output.checkpoint_interval": 1000, "numerics.window": 32,
         "model.velocity": "local", "time.scheme": "sbdf2", "model.omega": 0.005,
         "model.polarity.mode": "shape", "model.polarity.J_pol": 0.1, "model.zeta": 0.01,
         "model.alpha": 0.04, "numerics.threads": 1}


def one_run(duration: float, out: str) -> dict:
    """CPU seconds per step and the writer's CPU ms per frame of one run, here."""
    from spectralcells import observers
    from spectralcells import scene as scene_mod
    from spectralcells.runner import run_scene

    spent = [0.0]
    frames = [0]

    def timed(fn, count=False):
        def wrapper(self, *a, **k):
            t = time.process_time()
            try:
                return fn(self, *a, **k)
            finally:
                spent[0] += time.process_time() - t
                frames[0] += count
        return wrapper

    W = observers.NetCDFWriter
    W.__call__ = timed(W.__call__, count=True)
    W.finish = timed(W.finish)   # a tree that writes blocks flushes inside these two
    scene = scene_mod.load(ROOT / "runs" / "paper.toml",
                           {**SCENE, "time.duration": float(duration)})
    t0 = time.process_time()
    run_scene(scene, out, force=True, progress=False, png=False, quiet=True)
    total = time.process_time() - t0
    steps = scene.steps + scene.relax_steps
    return {"cpu_ms_per_step": 1e3 * (total - spent[0]) / steps,
            "writer_ms_per_frame": 1e3 * spent[0] / max(1, frames[0]),
            "writer_share": spent[0] / total, "frames": frames[0]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("trees", nargs="*", help="source trees, A then B (default: this one)")
    p.add_argument("--runs", type=int, default=3, help="alternations (runs per tree)")
    p.add_argument("--duration", type=float, default=1000.0, help="time units a run")
    p.add_argument("--csv", help="write one row per tree (medians over its runs)")
    p.add_argument("--labels", nargs="+", help="the trees' names in the CSV (default: "
                   "their git describe)")
    p.add_argument("--one", type=float, help=argparse.SUPPRESS)   # internal: one run
    p.add_argument("--out", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.one is not None:
        print(json.dumps(one_run(a.one, a.out)))
        return 0
    trees = [str(Path(t).resolve()) for t in (a.trees or [ROOT])]
    print(f"# load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs", flush=True)
    res = {t: [] for t in trees}
    scratch = Path(os.environ.get("TMPDIR", "/tmp")) / f"output_cost_{os.getpid()}.nc"
    for r in range(a.runs):
        for t in trees:
            env = dict(os.environ, PYTHONPATH=t, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
            out = subprocess.run([sys.executable, str(HERE), "--one", str(a.duration),
                                  "--out", str(scratch)], env=env, capture_output=True,
                                 text=True, check=True, cwd=t)
            row = json.loads(out.stdout.splitlines()[-1])
            res[t].append(row)
            print(f"run {r + 1} {t}: {row['cpu_ms_per_step']:.2f} ms/step, writer "
                  f"{row['writer_ms_per_frame']:.2f} ms/frame "
                  f"({100 * row['writer_share']:.1f} % of the run)", flush=True)
    scratch.unlink(missing_ok=True)
    rows = []
    labels = a.labels or [_label(t) for t in trees]
    if len(labels) != len(trees):
        p.error(f"--labels needs {len(trees)} names, one per tree")
    for t, label in zip(trees, labels):
        med = {k: float(np.median([x[k] for x in res[t]]))
               for k in ("cpu_ms_per_step", "writer_ms_per_frame", "writer_share")}
        rows.append({"tree": label, "runs": len(res[t]),
                     "step_ms": f"{med['cpu_ms_per_step']:.3f}",
                     "writer_ms_per_frame": f"{med['writer_ms_per_frame']:.3f}",
                     "writer_percent": f"{100 * med['writer_share']:.1f}"})
        print(f"{rows[-1]['tree']}: step {rows[-1]['step_ms']} ms CPU, writer "
              f"{rows[-1]['writer_ms_per_frame']} ms/frame, {rows[-1]['writer_percent']} % "
              "of the run (medians)")
    if a.csv:
        from _common import write_rows

        print(f"wrote {write_rows(a.csv, rows)}")
    return 0


def _label(tree: str) -> str:
    """The tree's commit (``git describe --always --dirty``), or its path."""
    try:
        return subprocess.run(["git", "describe", "--always", "--dirty"], cwd=tree,
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return tree


if __name__ == "__main__":
    sys.exit(main())
