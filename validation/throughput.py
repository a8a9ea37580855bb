"""Error against cost on the paper's monolayer: which ``dt`` and scheme reach the
throughput target at an error no worse than the finite-difference reference's.

    python validation/throughput.py            # writes results/throughput.csv

The validation study's monolayer scene (233 cells, paper parameters, velocity polarity,
no noise, from the cached relaxed layer) over ``--duration`` time units. Every run's
error is the validation study's measure (relative L2 of ``phi`` over all cells at the
final time, and the largest centre-of-mass distance) against the converged spectral
run (SBDF2, ``dt = 0.05``, ``h = 0.5``). Compared: the FD reference at ``h = 1`` and its
stable ``dt``, and the spectral solver at ``h = 1`` (SBDF1, exact translation) with the
explicit and the implicit velocity coupling (``numerics.coupling``), in float64 and
float32, over a ladder of ``dt``, for SBDF1 and SBDF2 (``--schemes``). The reference is
cached in ``results/cache``. With ``--stabilisers`` (windows only) the scheme's
stabiliser ``numerics.stabiliser`` is swept too and the rows get a ``stabiliser``
column: the same measure for the stabilised steps of validation/stabiliser.py, whose
own error leaves out the windows' and the grid's (it compares with a run on the same
windows)::

    python validation/throughput.py --windows 32 --no-box --schemes sbdf1,sbdf2 \
        --stabilisers 0,0.5 --dts 1,2,2.5 --csv validation/results/throughput_stabilised.csv

(each ``dt`` must divide ``--duration``, 20 by default).

Wall times here are single measurements on a shared
machine: the throughput figures in docs/performance.md come from ``spectralcells bench``
(ms per step) times the number of steps; this script supplies the errors.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fd_reference  # noqa: E402
from _common import (CACHE, RESULTS, cached, com_error, initial_fields, load_scene,  # noqa: E402
                     phi_error, run_fd, run_spectral, write_rows)

DTS = (0.25, 0.5, 1.0, 1.25, 2.0)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--dts", default=",".join(f"{d:g}" for d in DTS))
    p.add_argument("--schemes", default="sbdf1,sbdf2")
    p.add_argument("--csv", default=str(RESULTS / "throughput.csv"))
    p.add_argument("--windows", default="",
                   help="comma-separated numerics.window sizes: only the implicit coupling "
                        "with per-cell windows (and the whole box for comparison) is run")
    p.add_argument("--no-box", action="store_true",
                   help="with --windows: leave out the whole box's rows")
    p.add_argument("--dtypes", default="float64,float32")
    p.add_argument("--stabilisers", default="",
                   help="with --windows: comma-separated numerics.stabiliser values "
                        "(adds a stabiliser column)")
    a = p.parse_args(argv)
    base = load_scene("monolayer", {"time.duration": a.duration})
    T = a.duration

    def scene(h, dt, scheme="sbdf1", **over):
        o = {"domain.spacing": h, "time.dt": dt, "time.scheme": scheme,
             "time.output_interval": T}
        o.update(over)
        return base.with_overrides(o)

    init = {}
    stabilisers = [float(x) for x in a.stabilisers.split(",") if x]

    def stab(s):
        return {"stabiliser": s.numerics.stabiliser} if stabilisers else {}

    def start(s):
        h = s.domain.spacing
        if h not in init:
            init[h] = initial_fields(s)
        return init[h]

    print(f"reference: spectral sbdf2 h = 0.5 dt = 0.05 over {T:g} time units", flush=True)
    s = scene(0.5, 0.05, "sbdf2")
    ref = cached(CACHE / f"throughput-reference-T{T:g}.pkl",   # minutes to compute
                 lambda: run_spectral(s, *start(s), frames=1))
    rows = []

    def record(label, s, r):
        row = dict(method=label, scheme=s.time.scheme, h=s.domain.spacing, dt=s.time.dt,
                   coupling=s.numerics.coupling, dtype=s.numerics.dtype,
                   window=s.numerics.window, **stab(s),
                   error=phi_error(r, ref), com_error=com_error(r, ref, base.domain.size),
                   stable=r.stable, wall_s_per_time=r.wall_per_time, steps=s.steps)
        rows.append(row)
        print(f"  {label:9s} {row['coupling']:8s} {row['dtype']:7s} dt = {row['dt']:<5g} "
              f"error {row['error']:.3e}  CoM {row['com_error']:.3f}  "
              f"{row['wall_s_per_time']:.3f} s per time unit{'' if r.stable else '  DIVERGED'}",
              flush=True)

    s = scene(1.0, 0.05)
    dt_fd = max(d for d in (0.05, 0.04, 0.025)
                if d <= 0.8 * fd_reference.stable_dt_estimate(s))
    s = scene(1.0, dt_fd)
    fd = cached(CACHE / f"throughput-fd-h1-dt{dt_fd:g}-T{T:g}.pkl",   # minutes as well
                lambda: run_fd(s, *start(s), frames=1))
    record("fd", s, fd)
    windows = [float(x) for x in a.windows.split(",") if x]
    dtypes = a.dtypes.split(",")
    for scheme in a.schemes.split(",") if windows else ():
        for window in ([] if a.no_box else [0.0]) + windows:
            for S in stabilisers or [0.0]:
                for dtype in dtypes:
                    for dt in (float(x) for x in a.dts.split(",")):
                        s = scene(1.0, dt, scheme, **{"numerics.window": window,
                                                      "numerics.dtype": dtype,
                                                      "numerics.stabiliser": S})
                        record("spectral", s, run_spectral(s, *start(s), frames=1))
    for scheme in a.schemes.split(",") if not windows else ():
        for coupling in ("explicit", "implicit"):
            for dtype in dtypes:
                for dt in (float(x) for x in a.dts.split(",")):
                    s = scene(1.0, dt, scheme, **{"numerics.coupling": coupling,
                                                  "numerics.dtype": dtype})
                    record("spectral", s, run_spectral(s, *start(s), frames=1))
    path = write_rows(a.csv, rows)
    fd_err = rows[0]["error"]
    print(f"\nwrote {path}\n")
    print("| method | scheme | coupling | window | dtype | dt | phi error | CoM error | "
          "<= FD error |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ok = "yes" if r["error"] <= fd_err else "no"
        print(f"| {r['method']} | {r['scheme'] if r['method'] != 'fd' else 'heun'} | "
              f"{r['coupling'] if r['method'] != 'fd' else '-'} | "
              f"{r['window'] if r['method'] != 'fd' and r['window'] else '-'} | "
              f"{r['dtype'] if r['method'] != 'fd' else 'float64'} | {r['dt']:g} | "
              f"{r['error']:.2e} | {r['com_error']:.3f} | {ok if r['method'] != 'fd' else '-'} |")


if __name__ == "__main__":
    main()
