"""Observables of finished runs over one stretch of their time, as rows of a results table.

Runs of different lengths compare only over the same stretch: a short check run (the
whole box at ``zeta = 0.06``, 10000 time units) against the windowed runs of the full
protocol (30000) read over the short run's ``[t_min, t_max]``. The runs' netCDF files do
not outlive the machine; the rows do. One row per file, keyed by ``--keys`` (scene keys
read from the file's attributes), appended to ``--csv``; a file already in the table (by
name and stretch) is skipped.

    python runs/stretch_rows.py out/sweeps/alpha_line_zeta0.06/*.nc --t-min 2000 \\
        --t-max 10000 --keys numerics.window seed model.alpha \\
        --csv runs/results/stretch_zeta0.06.csv
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

OBSERVABLES = ("rearrangement_rate", "deformation", "speed", "vicsek", "state")


def row(path: Path, keys, t_min, t_max) -> dict:
    from spectralcells import analysis as an
    from spectralcells.ncattrs import read_param

    import xarray as xr
    with xr.open_dataset(path) as ds:
        last = float(ds.time[-1])
        if last < t_max:
            raise SystemExit(f"{path}: ends at t = {last:g}, before --t-max {t_max:g}")
        res = an.summary(ds, t_min=t_min, t_max=t_max)
        out = {"run": path.name}
        for k in keys:
            v = read_param(ds.attrs, k)
            out[k] = "" if v is None else (v.item() if hasattr(v, "item") else v)
    out.update(t_min=res["t_min"], t_max=res["t_max"], cells=res["cells"])
    out.update({k: res[k] for k in OBSERVABLES})
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="finished runs' netCDF files")
    p.add_argument("--t-min", type=float, required=True)
    p.add_argument("--t-max", type=float, required=True)
    p.add_argument("--keys", nargs="*", default=["seed"], help="scene keys as columns")
    p.add_argument("--csv", type=Path, required=True)
    a = p.parse_args(argv)
    if a.t_max <= a.t_min:
        raise SystemExit(f"--t-max {a.t_max:g} must be after --t-min {a.t_min:g}")
    have = []
    if a.csv.exists():
        with open(a.csv, newline="") as fh:
            have = list(csv.DictReader(fh))
    seen = {(r["run"], float(r["t_min"]), float(r["t_max"])) for r in have}
    new = []
    for path in a.runs:
        r = row(path, a.keys, a.t_min, a.t_max)
        if (r["run"], float(r["t_min"]), float(r["t_max"])) in seen:
            print(f"{path.name}: already in {a.csv}")
            continue
        new.append(r)
        print(f"{path.name}: rate {r['rearrangement_rate']:.4g}, D {r['deformation']:.4g}, "
              f"V {r['speed']:.4g}, V_a {r['vicsek']:.4g}", flush=True)
    if not new:
        return 0
    columns = list(have[0]) if have else list(new[0])
    if have and set(new[0]) != set(columns):
        raise SystemExit(f"{a.csv}'s columns {columns} are not this row's {list(new[0])}")
    with open(a.csv, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
        if not have:
            w.writeheader()
        for r in new:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
