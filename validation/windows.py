"""Per-cell windows against the whole box: the statistics of a long active run.

    python validation/windows.py                 # writes results/windows_stats.csv

The error of a window run against the whole-box solver after a short time is in
``validation/throughput.py --windows`` (the trajectories separate after that: the
layer is chaotic). What a user measures, though, are time averages: this script runs
the paper's monolayer (233 cells, 108 x 108, paper parameters, shape polarity, from the
bench's relaxed state) on the whole box and on windows of ``--windows`` for
``--duration`` time units at ``dt = --dt`` (SBDF1, implicit coupling), and compares
the time averages after ``--skip`` of: the mean cell speed, the Vicsek order
parameter ``|sum v_i| / sum |v_i|``, the mean area ``A/(pi R^2)``, the mean
deformation magnitude ``|D|`` and the free energy per cell, each with the standard
error of its mean over ``--blocks`` blocks of time. The solver's guards watch every
run: a run they stop (a cell outgrowing its window) is reported with the time it
stopped at, and its averages are over what it ran.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from _common import write_rows  # noqa: E402
from spectralcells import bench  # noqa: E402
from spectralcells.guards import DivergenceGuard, SimulationDiverged  # noqa: E402
from spectralcells.simulation import Observer, Simulation  # noqa: E402

RESULTS = HERE / "results"
QUANTITIES = ("speed", "vicsek", "area", "deformation", "free_energy_per_cell")


class Sample(Observer):
    def __init__(self, every, skip_step):
        self.every, self.skip, self.rows = every, skip_step, []

    def __call__(self, frame):
        if frame.step < self.skip:
            return
        r, sim = frame.rates, frame.sim
        R = sim.scene.cells.radius
        speed = np.hypot(r.vcx, r.vcy)
        self.rows.append((float(speed.mean()),
                          float(np.hypot(r.vcx.sum(), r.vcy.sum()) / max(speed.sum(), 1e-300)),
                          float(np.mean(r.area / (np.pi * R * R))),
                          float(np.mean(np.hypot(r.Dxx, r.Dxy))),
                          frame.free_energy() / sim.n))


def run(window, args, phi, theta):
    over = {"numerics.window": window, "time.dt": args.dt, "time.duration": args.duration,
            "model.polarity.mode": "shape"}
    scene = bench.bench_scene(233, 108.0, overrides=over)
    sim = Simulation(scene)
    state = sim.state_from_fields(phi, theta, np.random.default_rng(7))
    sample = Sample(max(1, round(args.every / args.dt)), round(args.skip / args.dt))
    t0 = time.perf_counter()
    stopped = ""
    try:
        sim.run(state, scene.steps, [DivergenceGuard.from_scene(scene), sample])
    except SimulationDiverged as exc:
        stopped = f"{exc.check} at t = {exc.time:g}"
        print(f"  window {window:g}: {exc}", flush=True)
    wall = time.perf_counter() - t0
    x = np.array(sample.rows)
    blocks = np.array_split(x, args.blocks)
    means = np.array([b.mean(axis=0) for b in blocks])
    return x.mean(axis=0), means.std(axis=0, ddof=1) / np.sqrt(args.blocks), wall, stopped


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--windows", default="24,32")   # 24 outgrown at t = 2260 (docs/performance.md)
    p.add_argument("--dt", type=float, default=1.0)
    p.add_argument("--duration", type=float, default=3000.0)
    p.add_argument("--skip", type=float, default=500.0)
    p.add_argument("--every", type=float, default=5.0)
    p.add_argument("--blocks", type=int, default=5)
    p.add_argument("--csv", default=str(RESULTS / "windows_stats.csv"))
    a = p.parse_args(argv)
    phi, theta = bench.relaxed_fields(233, 108.0, bench.PAPER_RELAX)
    rows = []
    for w in [0.0] + [float(x) for x in a.windows.split(",") if x]:
        mean, err, wall, stopped = run(w, a, phi, theta)
        row = {"window": w or "box", "wall_s": round(wall, 1), "stopped": stopped or "-"}
        for q, m, e in zip(QUANTITIES, mean, err):
            row[q], row[q + "_err"] = float(m), float(e)
        rows.append(row)
        print(row, flush=True)
    path = write_rows(a.csv, rows)
    print(f"\nwrote {path}\n")
    print(f"233 cells, SBDF1, dt = {a.dt:g}, averages over t = {a.skip:g}..{a.duration:g} "
          f"(+- standard error over {a.blocks} blocks)\n")
    print("| cells on | " + " | ".join(QUANTITIES) + " | wall s | stopped |")
    print("|---" * (len(QUANTITIES) + 3) + "|")
    for r in rows:
        print(f"| {r['window']} | " + " | ".join(f"{r[q]:.4g} +- {r[q + '_err']:.2g}"
                                                 for q in QUANTITIES)
              + f" | {r['wall_s']} | {r['stopped']} |")


if __name__ == "__main__":
    main()
