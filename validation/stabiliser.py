"""What the scheme's stabiliser (``numerics.stabiliser = S``) buys: the largest stable
and the largest accurate ``dt`` against ``S``, in both formulations, on windows of 32.

    python validation/stabiliser.py            # results/stabiliser.csv
    python validation/stabiliser.py --quick    # the local formulation, SBDF2 only
    python validation/stabiliser.py --quick --dtype float32 --stabilisers 0.5 --dts 2 \
        --csv stabiliser_float32.csv           # one setting in single precision
    python validation/stabiliser.py --quick --stabilisers 0.5 --dts 2 2.5 --duration 20 \
        --csv stabiliser_dt2.5.csv             # a rung that does not divide 24

The stabiliser moves ``S u`` from the explicit to the implicit side of the IMEX scheme
(:mod:`spectralcells.timestepping`). Without it the step is bounded by the stiff
explicit field terms (area constraint, repulsion: validation/STABILITY.md); with it the
bound moves out and the price is an error ``S`` times the scheme's extrapolation error.

For each formulation, scheme and ``S`` the same two measures as validation/local.py,
from the same cached relaxed layer:

* accuracy: the validation monolayer over 24 time units (a multiple of every rung;
  ``--duration`` for others), relative L2 error of ``phi`` against SBDF2 at ``dt =
  1/32`` without stabiliser on the same geometry;
* stability: 96 time units (the nearest whole number of steps) at the paper's
  parameters (``zeta = 0.02, alpha = 0.05``) under the solver's guards. The ``dt`` ladder stops at the first rung that fails.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (CACHE, RESULTS, cached, initial_fields, load_scene,  # noqa: E402
                     phi_error, run_spectral, write_rows)
from local import holds  # noqa: E402

DTS = (1.0, 1.5, 2.0, 3.0, 4.0)
STABILISERS = (0.0, 0.5, 1.0, 2.0)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="local formulation, SBDF2 only")
    p.add_argument("--dtype", default="float64", choices=["float64", "float32"],
                   help="the runs' precision (the reference stays float64)")
    p.add_argument("--dts", type=float, nargs="+", default=list(DTS))
    p.add_argument("--stabilisers", type=float, nargs="+", default=list(STABILISERS))
    p.add_argument("--duration", type=float, default=24.0,
                   help="time units of the accuracy runs (a multiple of every dt)")
    p.add_argument("--csv", help="file name in validation/results (default "
                                 "stabiliser.csv, stabiliser_quick.csv with --quick)")
    a = p.parse_args(argv)
    T = a.duration
    for dt in a.dts:
        if abs(T / dt - round(T / dt)) > 1e-9:
            p.error(f"--duration {T:g} is not a multiple of dt = {dt:g}")
    formulations = ("local",) if a.quick else ("local", "cell")
    schemes = ("sbdf2",) if a.quick else ("sbdf1", "sbdf2")
    rows = []
    for velocity in formulations:
        base = load_scene("monolayer", {"model.velocity": velocity, "time.duration": T,
                                        "time.output_interval": T,
                                        "numerics.window": 32.0})
        phi0, theta0 = initial_fields(base)
        ref_s = base.with_overrides({"time.dt": 1 / 32, "time.scheme": "sbdf2"})
        ref = cached(CACHE / f"{velocity}-reference-W32-T{T:g}.pkl",
                     lambda: run_spectral(ref_s, phi0, theta0, frames=1))
        for scheme in schemes:
            for S in a.stabilisers:
                for dt in a.dts:
                    over = {"time.dt": dt, "time.scheme": scheme, "numerics.stabiliser": S,
                            "numerics.dtype": a.dtype}
                    r = run_spectral(base.with_overrides(over), phi0, theta0, frames=1)
                    e = phi_error(r, ref) if r.stable else math.nan
                    # 96 time units, or the nearest whole number of steps
                    t_hold = dt * round(96.0 / dt)
                    ok, note, _ = holds(base.with_overrides(
                        {**over, "time.duration": t_hold, "time.output_interval": t_hold}),
                        phi0, theta0)
                    rows.append(dict(velocity=velocity, scheme=scheme, stabiliser=S, dt=dt,
                                     error=e, held=ok, guard=note,
                                     wall_s_per_time=r.wall_per_time, dtype=a.dtype,
                                     duration=T))
                    print(f"{velocity:5s} {scheme} S = {S:<4g} dt = {dt:<4g} error {e:.3e} "
                          f"{'holds' if ok else 'fails: ' + note}", flush=True)
                    if not ok:
                        break
    name = a.csv or ("stabiliser_quick.csv" if a.quick else "stabiliser.csv")
    print(f"wrote {write_rows(RESULTS / name, rows)}")


if __name__ == "__main__":
    main()
