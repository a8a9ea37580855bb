"""The windowed step's cost per cell as the layer grows: the paper's packing on windows
of 32 at 233, 3728 and 10^4 cells (108^2, 432^2 and 710^2 boxes), one thread, SBDF1 at
``dt = 1``, each case in a fresh process (``spectralcells bench``'s measurement, phi
output off: a box frame of 10^4 cells would be 5e9 values).

    python validation/cells_scaling.py --csv validation/results/cells_scaling.csv

The relaxed layers (100 time units) are ``spectralcells bench``'s cached ones, built on
first use (minutes for 10^4 cells). Run it with nothing else on the machine: the
per-cell ratio is the point.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS  # noqa: E402

LAYERS = ((233, 108.0, 20), (3728, 432.0, 5), (10000, 710.0, 5))


def main(argv=None) -> int:
    from spectralcells import bench

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--csv", default=str(RESULTS / "cells_scaling.csv"))
    p.add_argument("--dtype", default="float64")
    a = p.parse_args(argv)
    rows = []
    for cells, size, reps in LAYERS:
        case = bench.paper_case(scene="cells-window", cells=cells, size=size, dt=1.0,
                                dtype=a.dtype, relax=bench.SCALING_RELAX,
                                window=bench.WINDOW, reps=reps,
                                overrides={"output.fields": False})
        bench.relaxed_windows(cells, size, case["relax"], case["window"])
        rows.append(bench.run_case_subprocess(case))
        r = rows[-1]
        print(f"{cells:6d} cells: {r['ms_per_step']:.4g} ms/step, "
              f"{r['ns_per_cell_point']:.3g} ns per cell point, {r['peak_mb']:.0f} MB",
              flush=True)
    bench.write_csv(rows, a.csv)
    print(f"wrote {a.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
