"""The pointwise formulation (``model.velocity = "local"``): error against ``dt``, time
order, and the largest stable ``dt``, on the whole box and on windows of 32.

    python validation/local.py              # results/local_dt.csv, results/local_stability.csv
    python validation/local.py --quick      # windows only, fewer rungs

Accuracy: the validation monolayer (233 cells, paper parameters, velocity polarity, no
noise, from the cached relaxed layer) in the local formulation over 20 time units; the
error is the validation measure (relative L2 of ``phi`` at the end, largest
centre-of-mass distance) against SBDF2 at ``dt = 1/32`` on the same geometry, and the
observed order between successive rungs. Stability: the same layer over 96 time units
at the paper's parameters (``zeta = 0.02, alpha = 0.05``), under strong activity
(``zeta = 0.1, alpha = 0.2``) and with thin interfaces (``lam = 1``), with the solver's
guards; a rung holds when no guard fires.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import (CACHE, RESULTS, cached, com_error, initial_fields, load_scene,  # noqa: E402
                     order, phi_error, run_fd, run_spectral, write_rows)

CASES = {"paper": {}, "active": {"model.zeta": 0.1, "model.alpha": 0.2},
         "thin": {"model.lam": 1.0}}


def holds(scene, phi0, theta0):
    """``(held, note, wall)``: ``scene`` from ``(phi0, theta0)`` with its guards."""
    import numpy as np

    from spectralcells.guards import DivergenceGuard, SimulationDiverged
    from spectralcells.simulation import Simulation

    sim = Simulation(scene)
    st = sim.state_from_fields(phi0, theta0, np.random.default_rng(scene.seed))
    t0 = time.perf_counter()
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            sim.run(st, scene.steps, [DivergenceGuard.from_scene(scene)])
    except SimulationDiverged as exc:
        return False, str(exc).split(";")[0], time.perf_counter() - t0
    return True, "", time.perf_counter() - t0


def add_fd(base, phi0, theta0):
    """The FD reference's row of results/local_dt.csv: its error against the converged
    box reference, as validation/throughput.py measures it for the cell formulation."""
    import csv

    import fd_reference

    s = base.with_overrides({"time.dt": 0.05})
    dt_fd = max(d for d in (0.05, 0.04, 0.025) if d <= 0.8 * fd_reference.stable_dt_estimate(s))
    s = base.with_overrides({"time.dt": dt_fd})
    fd = cached(CACHE / f"local-fd-h1-dt{dt_fd:g}.pkl", lambda: run_fd(s, phi0, theta0, frames=1))
    ref = cached(CACHE / "local-reference-W0.pkl", None)
    path = RESULTS / "local_dt.csv"
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["window"] != "fd"]
    rows.append(dict(window="fd", scheme="heun", dt=dt_fd, error=phi_error(fd, ref),
                     com_error=com_error(fd, ref, base.domain.size), order=math.nan,
                     stable=fd.stable, wall_s_per_time=fd.wall_per_time))
    print(f"FD h = 1 dt = {dt_fd:g}: error {rows[-1]['error']:.3e}", flush=True)
    print(f"wrote {write_rows(path, rows)}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="windows only, fewer rungs")
    p.add_argument("--stability-only", action="store_true",
                   help="only the stability ladder (results/local_stability.csv)")
    p.add_argument("--fd", action="store_true",
                   help="only add the FD reference (h = 1, its stable dt) against the box "
                        "reference to results/local_dt.csv (after a full run)")
    a = p.parse_args(argv)
    windows = (32.0,) if a.quick else (32.0, 0.0)
    dts = (0.25, 0.5, 1.0, 2.0) if a.quick else (0.125, 0.25, 0.5, 1.0, 2.0)
    base = load_scene("monolayer", {"model.velocity": "local", "time.duration": 20.0,
                                    "time.output_interval": 20.0})
    phi0, theta0 = initial_fields(base)
    if a.fd:
        return add_fd(base, phi0, theta0)
    rows = []
    for window in windows if not a.stability_only else ():
        ref_s = base.with_overrides({"time.dt": 1 / 32, "time.scheme": "sbdf2",
                                     "numerics.window": window})
        ref = cached(CACHE / f"local-reference-W{window:g}.pkl",
                     lambda: run_spectral(ref_s, phi0, theta0, frames=1))
        for scheme in ("sbdf1", "sbdf2"):
            prev = None
            for dt in dts:
                s = base.with_overrides({"time.dt": dt, "time.scheme": scheme,
                                         "numerics.window": window})
                r = run_spectral(s, phi0, theta0, frames=1)
                e = phi_error(r, ref)
                row = dict(window=window, scheme=scheme, dt=dt, error=e,
                           com_error=com_error(r, ref, base.domain.size),
                           order=order(e, prev) if prev is not None else math.nan,
                           stable=r.stable, wall_s_per_time=r.wall_per_time)
                prev = e
                rows.append(row)
                print(f"W = {window:g} {scheme} dt = {dt:<5g} error {e:.3e} CoM "
                      f"{row['com_error']:.3f} order {row['order']:.2f}", flush=True)
    if rows:
        name = "local_dt_quick.csv" if a.quick else "local_dt.csv"
        print(f"wrote {write_rows(RESULTS / name, rows)}")

    srows = []
    for case, over in CASES.items():
        for window in windows if case == "paper" else windows[:1]:
            for scheme in ("sbdf1", "sbdf2"):
                # the small rungs on windows only (the box costs 15 times more a step)
                for dt in ((0.125, 0.25) if window else ()) + (0.5, 1.0, 1.5, 2.0):
                    s = base.with_overrides({**over, "time.dt": dt, "time.scheme": scheme,
                                             "numerics.window": window,
                                             "time.duration": 96.0,
                                             "time.output_interval": 96.0})
                    ok, note, wall = holds(s, phi0, theta0)
                    srows.append(dict(case=case, window=window, scheme=scheme, dt=dt,
                                      held=ok, guard=note))
                    print(f"{case:7s} W = {window:g} {scheme} dt = {dt:<4g} "
                          f"{'holds' if ok else 'fails: ' + note} ({wall:.0f} s)", flush=True)
    name = "local_stability_quick.csv" if a.quick else "local_stability.csv"
    print(f"wrote {write_rows(RESULTS / name, srows)}")


if __name__ == "__main__":
    main()
