"""Does the box's scatter (``kernels.cell_sums``) lose its two threads to where FFTW's
threads left the windows? docs/performance.md, "Where the two-thread step loses".

    python validation/scatter_after_transform.py --csv validation/results/scatter_after_transform.csv

The paper scene on windows of 32 (rigid cells, five steps from the relaxed state that
``validation/ab_step.py`` uses), at ``numerics.threads = 2``. The scatter of the step's
own ``phi`` and ``lap phi`` is timed on one and on two threads: right after the
layer's threaded inverse transform of ``phi`` (each FFTW thread wrote half the cells),
after a one-thread transform of the same spectra (one core wrote them all), and back
to back (no transform between); once as the package runs, and once with pyFFTW
imported before spectralcells,
so that FFTW's OpenMP runtime and numba's stay two (docs/performance.md, "Threads"):
the script runs both, each in a process of its own. Medians of ``--reps`` calls,
median over ``--rounds`` rounds.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parent))

if "--separate" in sys.argv:
    import pyfftw  # noqa: F401  (first: two OpenMP runtimes)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--reps", type=int, default=150)
    p.add_argument("--csv")
    p.add_argument("--separate", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--one", action="store_true", help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if not a.one:
        rows = []
        for extra in ([], ["--separate"]):
            out = subprocess.run([sys.executable, str(HERE), "--one", "--rounds",
                                  str(a.rounds), "--reps", str(a.reps)] + extra,
                                 env=dict(os.environ, NUMBA_NUM_THREADS="2"),
                                 capture_output=True, text=True, check=True)
            rows += json.loads(out.stdout.splitlines()[-1])
        for r in rows:
            print(f"{r['runtimes']:20s} {r['threads']} thread(s) {r['before']:40s} "
                  f"{r['us_median']:>6s} us")
        if a.csv:
            from _common import write_rows

            write_rows(Path(a.csv), rows)
        return 0
    return measure(a)


def measure(a) -> int:
    import numpy as np

    import spectralcells  # noqa: F401  (before pyFFTW unless --separate imported it)
    import pyfftw

    from ab_step import ROOT, state_file
    from spectralcells import kernels as K
    from spectralcells import scene as scene_mod
    from spectralcells.simulation import Simulation, fields_to_state

    ov = {"numerics.threads": 2, "numerics.dtype": "float64", "cells.relax": 0.0,
          "guards.every": 0, "guards.accuracy_every": 0, "numerics.window": 32.0}
    sim = Simulation(scene_mod.load(ROOT / "runs" / "paper.toml", ov))
    with np.load(state_file("windows")) as f:
        st = fields_to_state(sim.cell_grid, f["phi"], f["theta"], np.random.default_rng(1))
        st.origin = f["origin"].copy()
    for _ in range(5):
        st = sim.advance(st, sim.evaluate(st))
    b = sim.layer._buffers()
    inv = b["inv_phi"]
    spectra = inv.input_array.copy()        # the transform destroys its input
    one = pyfftw.FFTW(inv.input_array, inv.output_array, axes=(-2, -1),
                      direction="FFTW_BACKWARD", flags=("FFTW_MEASURE", "FFTW_DESTROY_INPUT"),
                      threads=1)
    inv.input_array[:] = spectra
    phi, lap = inv.output_array, b["inv_lap"].output_array
    oy, ox, order = sim.layer.geometry.frames(st.origin)
    n = phi.shape[0]
    Dxx, Dxy = np.zeros(n), np.zeros(n)
    NY, NX = sim.grid.shape
    cases = []
    for threads, k in ((2, sim.layer.ops.kernels), (1, K.Kernels(1))):
        for before, plan in (("after the two-thread inverse transform", inv),
                             ("after a one-thread inverse transform", one),
                             ("back to back", None)):
            cases.append((threads, before, k, plan))
    times = {c[:2]: [] for c in cases}
    for _ in range(a.rounds):
        for threads, before, k, plan in cases:
            ts = []
            for _ in range(a.reps):
                if plan is not None:
                    inv.input_array[:] = spectra
                    plan.execute()
                t0 = time.perf_counter()
                k.cell_sums(phi, lap, oy, ox, order, Dxx, Dxy, True, True, True, NY, NX)
                ts.append(time.perf_counter() - t0)
            times[(threads, before)].append(1e6 * float(np.median(ts)))
    runtimes = "two OpenMP runtimes" if a.separate else "one OpenMP runtime"
    rows = [{"runtimes": runtimes, "threads": th, "before": before,
             "us_median": f"{np.median(v):.0f}", "us_min_round": f"{min(v):.0f}",
             "us_max_round": f"{max(v):.0f}", "rounds": a.rounds}
            for (th, before), v in times.items()]
    print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
