"""What two threads can buy on this machine at all: a streaming triad
``a = b + s c`` (numba, ``prange``) on arrays that fit the caches and on arrays that do
not, at one thread and at two.

    python validation/bandwidth.py

The windowed step's passes each read and write a few arrays of the layer once, like
the triad: if the triad's two-thread speed-up on arrays of the step's size (233 windows
of 32 x 32: 1.9 MB an array; 3728 windows: 31 MB) stays near one, memory bandwidth,
not the code, caps the passes' speed-up here. Medians of ``--reps`` calls, in this
process (numba's thread count set per call). Meaningless on a busy machine.
"""
from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np


@numba.njit(parallel=True, cache=True)
def triad(a, b, c, s):
    for i in numba.prange(a.shape[0]):
        a[i] = b[i] + s * c[i]


def gbs(n, threads, reps):
    a, b, c = np.zeros(n), np.random.rand(n), np.random.rand(n)
    numba.set_num_threads(threads)
    triad(a, b, c, 0.5)
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        triad(a, b, c, 0.5)
        ts.append(time.perf_counter() - t0)
    t = float(np.median(ts))
    return 3 * 8 * n / t / 1e9, t


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--reps", type=int, default=50)
    a = p.parse_args(argv)
    print(f"# load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs, "
          f"numba {numba.__version__}, layer {numba.config.THREADING_LAYER}")
    print(f"{'array':>10s} {'GB/s, 1':>9s} {'GB/s, ' + str(a.threads):>9s} {'speed-up':>9s}")
    for mb in (0.25, 1.9, 8, 31, 128):
        n = int(mb * 2 ** 20 / 8)
        one, _ = gbs(n, 1, a.reps)
        many, _ = gbs(n, min(a.threads, numba.config.NUMBA_NUM_THREADS), a.reps)
        print(f"{mb:8.2f} MB {one:9.1f} {many:9.1f} {many / one:8.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
