"""What starting a parallel region costs when the threads have gone to sleep: the box's
scatter (:func:`spectralcells.kernels.cell_sums`, serial, against its two-thread
partition into bands) called back to back and with a pause of Python between calls,
as the step has between its passes (FFTW's transforms, box fields, bookkeeping).

    python validation/thread_wakeup.py [--gaps 0 50 200 1000] [--reps 200]

The paper's layer on windows of 32 (:mod:`ab_step`'s cached relaxed state, 233 cells),
the sums the local formulation's step asks for (``sum phi^2`` and ``sum lap phi``), in
this process. With two OpenMP runtimes and their short spin
(``SPECTRALCELLS_SHARED_OPENMP=0``) the threads sleep soon after a region's end, and a
pause longer than that makes the next region wake them; with the package's one runtime
they spin ten times as long. Meaningless on a busy machine: stop other runs first.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parent))


def busy(seconds: float) -> None:
    """Python running for ``seconds`` (not sleeping: the step's gaps are busy)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        pass


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--gaps", type=float, nargs="+", default=[0, 50, 200, 1000],
                   help="microseconds of Python between calls")
    p.add_argument("--reps", type=int, default=200)
    a = p.parse_args(argv)

    import ab_step
    from spectralcells import kernels

    with np.load(ab_step.state_file("windows")) as f:
        phi = np.ascontiguousarray(f["phi"], dtype=np.float64)
        origin = f["origin"].astype(np.int64)
    lap = np.ascontiguousarray(phi[:, ::-1, :])          # any field: only the time counts
    oy, ox = np.ascontiguousarray(origin[:, 0]), np.ascontiguousarray(origin[:, 1])
    order = np.arange(len(phi), dtype=np.int64)
    zero = np.zeros(len(phi))
    args = (phi, lap, oy, ox, order, zero, zero, True, False, False, 108, 108)
    one, two = kernels.Kernels(1), kernels.Kernels(2)
    for k in (one, two):
        k.cell_sums(*args)                               # compile and warm up
    print(f"{'gap (us)':>9s} {'serial (ms)':>12s} {'two threads (ms)':>17s}")
    for gap in a.gaps:
        res = []
        for k in (one, two):
            ts = []
            for _ in range(a.reps):
                busy(gap * 1e-6)
                t0 = time.perf_counter()
                k.cell_sums(*args)
                ts.append(time.perf_counter() - t0)
            res.append(1e3 * float(np.median(ts)))
        print(f"{gap:9.0f} {res[0]:12.3f} {res[1]:17.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
