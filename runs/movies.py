"""The supplementary movies at their stated size: each run's observables over the
movie's stretch, its state and, for a flock, which of section 3.4's kinds it is; a
snapshot of its last frame and a short GIF.

    .venv/bin/python runs/movies.py out/movies/movie4_local.nc out/movies/movie4_cell.nc

Each run is a movie scene (``runs/movie1.toml`` .. ``movie4.toml``) run in one velocity
formulation, with its ``phi`` frames and its recorded neighbour graph. Observables after
``--t-min`` (default 1000 time units after the relaxation, as ``runs/fig3.py``) by
:func:`spectralcells.analysis.summary`, the state and the flock kind
(:func:`spectralcells.analysis.flock_kind`) with the paper's thresholds carried over to
the run's cell count. Writes one row per run to ``runs/results/movies.csv`` (a run
already there is replaced), ``runs/figures/<run>.png`` (the last frame) and, with
``--gif``, ``runs/figures/<run>.gif`` (every ``--every``-th stored frame, small).
``runs/make_results.py`` makes the table from the CSV.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))
CSV = ROOT / "runs" / "results" / "movies.csv"
FIGURES = ROOT / "runs" / "figures"
COLUMNS = ["run", "model.velocity", "model.polarity.mode", "model.alpha", "model.zeta",
           "model.omega", "cells", "box", "time.dt", "numerics.window", "t_min", "t_max",
           "rearrangement_rate", "deformation", "speed", "vicsek", "state", "flock"]


def row_of(path: Path, t_min: float) -> dict:
    import xarray as xr

    from spectralcells import analysis

    with xr.open_dataset(path) as ds:
        params = lambda key: analysis.read_param(ds.attrs, key)  # noqa: E731
        s = analysis.summary(ds, t_min)
        n = s["cells"]
        row = {"run": path.stem, "cells": n, "box": f"{analysis.box_size(ds)[0]:g}",
               "t_min": f"{s['t_min']:g}", "t_max": f"{s['t_max']:g}", "state": s["state"],
               "flock": analysis.flock_kind(s["rearrangement_rate"], s["vicsek"], n)}
        for key in ("model.velocity", "model.polarity.mode", "model.alpha", "model.zeta",
                    "model.omega", "time.dt", "numerics.window"):
            v = params(key)
            row[key] = v if isinstance(v, str) else f"{float(v):g}"
        for key in ("rearrangement_rate", "deformation", "speed", "vicsek"):
            row[key] = f"{s[key]:.6g}"
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="movie runs (netCDF with phi frames)")
    p.add_argument("--t-min", type=float, default=1000.0,
                   help="drop the stretch before this time (default 1000)")
    p.add_argument("--gif", action="store_true", help="also write runs/figures/<run>.gif")
    p.add_argument("--every", type=int, default=8,
                   help="with --gif: every k-th stored phi frame (default 8)")
    a = p.parse_args(argv)
    missing = [str(r) for r in a.runs if not r.is_file()]
    if missing:
        p.error(f"no such run: {', '.join(missing)}")
    from spectralcells import plotting

    FIGURES.mkdir(parents=True, exist_ok=True)
    new = []
    for path in a.runs:
        new.append(row_of(path, a.t_min))
        print(f"{path.stem}: {new[-1]['state']} {new[-1]['flock']}".rstrip(), flush=True)
        print(f"wrote {plotting.snapshot(path, FIGURES / f'{path.stem}.png', dpi=60)}")
        if a.gif:
            print(f"wrote {plotting.movie(path, FIGURES / f'{path.stem}.gif', every=a.every, dpi=45)}")
    kept = []
    if CSV.exists():
        with open(CSV, newline="") as fh:
            kept = list(csv.DictReader(fh))
    names = {r["run"] for r in new}
    out = sorted([r for r in kept if r["run"] not in names] + new, key=lambda r: r["run"])
    from _common import write_rows

    write_rows(CSV, out, COLUMNS, lineterminator="\n")
    print(f"wrote {CSV} ({len(out)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
