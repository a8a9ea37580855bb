"""What the windowed step's passes cost alone, and whether fusing or re-planning them
pays: the measurements behind docs/performance.md's "What caps the windowed step".

    python validation/pass_costs.py --csv validation/results/pass_costs.csv

On the paper's layer on windows of 32 (233 cells, half spectra ``32 x 17``), one
thread, in this process, each variant alternated with the others for ``--rounds``
rounds of medians over ``--reps`` calls:

* the batched window transforms (forward and inverse, 233 fields) planned with
  ``FFTW_MEASURE`` (the package's planner) and with ``FFTW_PATIENT``;
* the spectra pass (:func:`spectralcells.kernels.prepare_spectra`, inputs of the
  ``phi`` and ``lap phi`` transforms and the Parseval integrals) and the gradient
  inputs (:func:`spectralcells.kernels.gradient_inputs`, the local formulation) as two
  passes, against the two fused into one pass over the spectra (a prototype here, not
  in the package), which reads each spectrum once instead of twice;
* the step's rhs (one SBDF1 term with the translation, in place) followed by the
  diagonal solve as a pass of its own, against the solve in the rhs's pass
  (``combine(..., diagonal=d)``, the package's windowed step).

A pass that only reads less does not get faster when its time goes into writing its
outputs: the fused pass writes the same four arrays.

Then, inside the step (the paper scene relaxed for 100 time units on windows of 32,
the cell formulation at SBDF1 and the local one at SBDF2, ``dt = 1``), each fused
kernel timed as the step calls it and again at once on copies of its arrays, fresh
in cache (``us_hot``): if the passes waited on memory, the repeat would be much faster
and blocking the step over groups of cells (each group's passes one after the other,
in cache) would pay. The in-place kernels of the time step are timed once.

``--only TEXT`` times only the variants whose name contains ``TEXT`` and skips the
step, e.g. ``--only solve --csv validation/results/pass_costs_solve.csv``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS, median_seconds, write_rows  # noqa: E402

CELLS, W = 233, 32


def _fused_prototype():
    import numba

    @numba.njit(error_model="numpy")
    def fused(a, scale, k2, wxx, wxy, w, phi_in, lap_in, Dxx, Dxy, area, kxs, kys,
              gx_in, gy_in):
        n, ny, nk2 = a.shape
        for i in range(n):
            axx = 0.0
            axy = 0.0
            a2 = 0.0
            for j in range(ny):
                for k in range(nk2):
                    p = a[i, j, k]
                    phi_in[i, j, k] = p * scale
                    lap_in[i, j, k] = p * k2[j, k]
                    p2 = p * p
                    a2 += w[j, k] * p2
                    axx += wxx[j, k] * p2
                    axy += wxy[j, k] * p2
                cy = kys[j]
                for m in range(nk2 // 2):
                    p = a[i, j, 2 * m]
                    q = a[i, j, 2 * m + 1]
                    cx = kxs[m]
                    gx_in[i, j, 2 * m] = -(q * cx)
                    gx_in[i, j, 2 * m + 1] = p * cx
                    gy_in[i, j, 2 * m] = -(q * cy)
                    gy_in[i, j, 2 * m + 1] = p * cy
            area[i] = a2
            Dxx[i] = -0.5 * axx
            Dxy[i] = -axy
    return fused


def cases():
    """``{name: callable}`` of the variants, on random data of the paper layer's shapes."""
    import pyfftw

    from spectralcells import kernels as K

    rng = np.random.default_rng(0)
    nk = W // 2 + 1
    out = {}
    for flag in ("FFTW_MEASURE", "FFTW_PATIENT"):
        r = pyfftw.empty_aligned((CELLS, W, W), "float64")
        c = pyfftw.empty_aligned((CELLS, W, nk), "complex128")
        fwd = pyfftw.FFTW(r, c, axes=(-2, -1), direction="FFTW_FORWARD",
                          flags=(flag, "FFTW_DESTROY_INPUT"), threads=1)
        r2 = pyfftw.empty_aligned((CELLS, W, W), "float64")
        c2 = pyfftw.empty_aligned((CELLS, W, nk), "complex128")
        inv = pyfftw.FFTW(c2, r2, axes=(-2, -1), direction="FFTW_BACKWARD",
                          flags=(flag, "FFTW_DESTROY_INPUT"), threads=1)
        r[:] = rng.random(r.shape)
        c2[:] = rng.random(c2.shape)
        name = flag.split("_")[1].lower()
        out[f"forward transform, {name}"] = fwd.execute
        out[f"inverse transform, {name}"] = inv.execute
    a = (rng.random((CELLS, W, nk)) + 1j * rng.random((CELLS, W, nk))).view(float)
    tab = K.interleave(rng.random((W, nk)))
    phi_in, lap_in, gx, gy = (np.empty_like(a) for _ in range(4))
    Dxx, Dxy, area = np.empty(CELLS), np.empty(CELLS), np.empty(CELLS)
    s = np.zeros((W, 2 * nk))
    kxs, kys = rng.random(nk), rng.random(W)

    def spectra():
        K.prepare_spectra(a, 0.5, tab, tab, tab, tab, phi_in, lap_in, True, Dxx, Dxy, area,
                          s, s, 0.0, False)

    def gradient():
        K.gradient_inputs(a, kxs, kys, gx, gy)

    # the step's rhs and its diagonal solve (windows: no rank-one coupling)
    from spectralcells.grid import Grid

    g = Grid((W, W), 1.0)
    be = g.backend("numba")
    u = rng.standard_normal((CELLS, W, nk)) + 1j * rng.standard_normal((CELLS, W, nk))
    N = 1e-3 * (rng.standard_normal(u.shape) + 1j * rng.standard_normal(u.shape))
    d = 1.0 + 0.5 * g.k2
    shift = be.shift(rng.uniform(-0.1, 0.1, CELLS), rng.uniform(-0.1, 0.1, CELLS))
    one_term = [(u, 1.0, N, 1.0, True)]

    def rhs_then_solve():
        rhs, _ = be.combine(one_term, shift, out=u)
        be.solve(rhs, d)

    out["rhs pass, then the solve's pass"] = rhs_then_solve
    out["rhs pass with the solve"] = lambda: be.combine(one_term, shift, out=u, diagonal=d)

    fused = _fused_prototype()
    out["spectra pass"] = spectra
    out["gradient inputs pass"] = gradient
    out["spectra + gradient, two passes"] = lambda: (spectra(), gradient())
    out["spectra + gradient, one fused pass"] = lambda: fused(
        a, 0.5, tab, tab, tab, tab, phi_in, lap_in, Dxx, Dxy, area, kxs, kys, gx, gy)
    return out


HOT_KERNELS = ("prepare_spectra", "gradient_inputs", "cell_sums", "pressure", "local_rate",
               "local_rate_pointwise")
ONCE_KERNELS = ("shift_axpy", "shift_axpy_inplace", "solve_rank1")


def in_step(velocity: str, steps: int = 50, skip: int = 5) -> list[dict]:
    """Rows: each kernel of the windowed step, as called in it and repeated hot."""
    from spectralcells import bench
    from spectralcells.simulation import Simulation, fields_to_state

    ov = {"time.scheme": "sbdf2" if velocity == "local" else "sbdf1", "time.dt": 1.0,
          "numerics.window": 32.0, "model.velocity": velocity}
    sim = Simulation(bench.bench_scene(CELLS, 108.0, 1.0, 1, "float64", ov))
    phi, origin, theta = bench.relaxed_windows(CELLS, 108.0, bench.SCALING_RELAX, 32.0)
    state = fields_to_state(sim.cell_grid, phi, theta, np.random.default_rng(1))
    state.origin = origin.copy()
    kernels = sim.layer.ops.kernels
    cold, hot = {}, {}

    def timed(name, fn):
        def call(*args):
            t0 = time.perf_counter()
            out = fn(*args)
            cold.setdefault(name, []).append(time.perf_counter() - t0)
            if name in HOT_KERNELS:
                # on copies of its arrays, fresh in cache (some kernels write over an
                # input, and the run must go on as it would)
                again = [np.copy(x) if isinstance(x, np.ndarray) else x for x in args]
                t0 = time.perf_counter()
                fn(*again)
                hot.setdefault(name, []).append(time.perf_counter() - t0)
            return out
        return call

    for name in HOT_KERNELS + ONCE_KERNELS:
        setattr(kernels, name, timed(name, getattr(kernels, name)))
    for _ in range(steps):
        state = sim.advance(state, sim.evaluate(state))
    return [{"study": "in the step", "pass": name, "formulation": velocity,
             "us_median": f"{1e6 * np.median(t[skip:]):.0f}",
             "us_hot": f"{1e6 * np.median(hot[name][skip:]):.0f}" if name in hot else ""}
            for name, t in cold.items()]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--reps", type=int, default=300)
    p.add_argument("--csv", default=str(RESULTS / "pass_costs.csv"))
    p.add_argument("--only", help="only the variants alone whose name contains this")
    a = p.parse_args(argv)
    fns = {k: f for k, f in cases().items() if a.only is None or a.only in k}
    times = {k: [] for k in fns}
    for _ in range(a.rounds):
        for k, fn in fns.items():
            times[k].append(1e6 * median_seconds(fn, a.reps))
    rows = [{"study": "alone", "pass": k, "formulation": "", "us_median": f"{np.median(v):.0f}",
             "us_hot": "", "us_min_round": f"{min(v):.0f}", "us_max_round": f"{max(v):.0f}",
             "rounds": a.rounds} for k, v in times.items()]
    if a.only is None:
        rows += in_step("cell") + in_step("local")
    for r in rows:
        print(f"{r['study']:12s} {r['pass']:40s} {r['formulation']:6s} {r['us_median']:>6s} us"
              f"  hot {r.get('us_hot', '')}")
    write_rows(Path(a.csv), rows, fieldnames=list(rows[0]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
