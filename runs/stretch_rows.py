"""Observables of finished runs over one stretch of their time, as rows of a results table.

Runs of different lengths compare only over the same stretch: a short check run (the
whole box at ``zeta = 0.06``, 10000 time units) against the windowed runs of the full
protocol (30000) read over the short run's ``[t_min, t_max]``. The runs' netCDF files do
not outlive the machine; the rows do. One row per file, keyed by ``--keys`` (scene keys
read from the file's attributes), appended to ``--csv``; a file already in the table (by
name, stretch and keys) is skipped.

    python runs/stretch_rows.py out/sweeps/alpha_line_zeta0.06/*.nc --t-min 2000 \\
        --t-max 10000 --keys numerics.window seed model.alpha \\
        --csv runs/results/stretch_zeta0.06.csv
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "validation"))

from _common import append_row  # noqa: E402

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
    def ident(r):   # a file name is not unique across sweeps: its keys' values with it
        return (r["run"], float(r["t_min"]), float(r["t_max"]),
                *(r.get(k, "") for k in a.keys))

    seen = {ident(r) for r in have}
    for path in a.runs:
        r = row(path, a.keys, a.t_min, a.t_max)
        # as the file holds it, so that a row already there compares equal
        r = {k: (f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in r.items()}
        if ident(r) in seen:
            print(f"{path.name}: already in {a.csv}")
            continue
        print(f"{path.name}: rate {r['rearrangement_rate']}, D {r['deformation']}, "
              f"V {r['speed']}, V_a {r['vicsek']}", flush=True)
        try:        # _common.append_row refuses a row that would shift the columns
            append_row(a.csv, r)
        except ValueError as exc:
            raise SystemExit(str(exc)) from None
        seen.add(ident(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
