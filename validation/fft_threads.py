"""Whether the batched transforms could use two cores better than FFTW's threads do:
a forward-inverse pair of one batch of real 2D transforms (the layer's cells) on one
thread, on two of FFTW's threads, and as two one-thread plans on the two halves of the
batch run at once from two Python threads (pyFFTW releases the GIL while a plan runs).

    python validation/fft_threads.py --csv validation/results/fft_threads.csv

Shapes: the paper's 233 cells on the whole box (108 x 108) and on windows of 32, and
3728 windows of 32 (``runs/large.toml``). Plans as the package makes them
(``FFTW_MEASURE``, the inverse ``FFTW_DESTROY_INPUT``), float64; medians of ``--reps``
pairs, ``--rounds`` rounds in one process. If the halves beat FFTW's two threads, the
step could split its batches itself; if neither reaches two, something the two threads
share (the caches, memory, the host's other load) caps the transforms, not how FFTW
divides them. Meaningless on a busy machine: stop other runs first.
"""
from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import spectralcells  # noqa: E402,F401  (first: pyFFTW's OpenMP calls bind to the shared runtime)
import numpy as np  # noqa: E402
import pyfftw  # noqa: E402

from _common import median_seconds, write_rows  # noqa: E402

SHAPES = (("box", 233, 108), ("windows", 233, 32), ("windows", 3728, 32))


def plans(cells: int, side: int, threads: int):
    """A forward and an inverse plan of ``cells`` real ``side x side`` transforms."""
    real = pyfftw.empty_aligned((cells, side, side), "float64")
    spec = pyfftw.empty_aligned((cells, side, side // 2 + 1), "complex128")
    fwd = pyfftw.FFTW(real, spec, axes=(1, 2), threads=threads, flags=("FFTW_MEASURE",))
    inv = pyfftw.FFTW(spec, real, axes=(1, 2), direction="FFTW_BACKWARD", threads=threads,
                      flags=("FFTW_MEASURE", "FFTW_DESTROY_INPUT"))
    real[:] = np.random.default_rng(0).random(real.shape)
    return fwd, inv


def measure(cells: int, side: int, reps: int, rounds: int) -> dict:
    """ms per forward-inverse pair: one thread, FFTW's two threads, two halves at once
    (the medians' range over the rounds)."""
    one = plans(cells, side, 1)
    two = plans(cells, side, 2)
    half = cells // 2
    lower, upper = plans(half, side, 1), plans(cells - half, side, 1)
    pool = ThreadPoolExecutor(1)

    def pair(p):
        p[0]()
        p[1]()

    def halves():
        other = pool.submit(pair, lower)
        pair(upper)
        other.result()

    out = {"one": [], "two": [], "halves": []}
    for _ in range(rounds):
        out["one"].append(1e3 * median_seconds(lambda: pair(one), reps))
        out["two"].append(1e3 * median_seconds(lambda: pair(two), reps))
        out["halves"].append(1e3 * median_seconds(halves, reps))
    pool.shutdown()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reps", type=int, default=15)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--csv", help="write the rows here")
    a = p.parse_args(argv)
    print(f"# load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} CPUs")
    rows = []
    for geometry, cells, side in SHAPES:
        r = measure(cells, side, a.reps if cells < 1000 else max(3, a.reps // 3), a.rounds)
        one, two, halves = (float(np.median(r[k])) for k in ("one", "two", "halves"))
        row = {"geometry": geometry, "cells": cells, "side": side,
               "ms_one_thread": f"{one:.3f}", "ms_fftw_two_threads": f"{two:.3f}",
               "ms_two_halves": f"{halves:.3f}",
               "speedup_fftw": f"{one / two:.2f}", "speedup_halves": f"{one / halves:.2f}",
               "rounds": a.rounds}
        rows.append(row)
        print(f"{geometry:8s} {cells:5d} x {side:3d}^2: one thread {one:8.2f} ms, FFTW's two "
              f"{two:8.2f} ({one / two:.2f}x), two halves {halves:8.2f} ({one / halves:.2f}x)"
              f"   rounds: {', '.join(f'{x:.2f}' for x in r['one'])} / "
              f"{', '.join(f'{x:.2f}' for x in r['two'])} / "
              f"{', '.join(f'{x:.2f}' for x in r['halves'])}", flush=True)
    if a.csv:
        print(f"wrote {write_rows(a.csv, rows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
