"""Fig. 3's correlations: velocity-velocity and vorticity-vorticity correlation
functions of the movie runs (800 cells, 200 x 200) and of the diagrams' 233-cell runs
(panels c-f), and where each first crosses zero, in cell diameters.

    .venv/bin/python runs/fig3.py out/movies/movie1_local.nc out/movies/movie2_local.nc
    .venv/bin/python runs/fig3.py --field voronoi --t-min 10000 out/sweeps/fig2c_local/*_alpha=0.02.nc

Each run is a movie scene (``runs/movie1.toml``: inter-cellular driving, ``alpha = 0,
zeta = 0.034``; ``movie2.toml``: polar driving, ``alpha = 0.062, zeta = 0``; ``omega =
0.005``, the shape rule) with its ``phi`` frames. The coarse-grained velocity is
``v(x) = sum_i phi_i v_i / sum_i phi_i`` of the cells' centre-of-mass velocities
(:func:`spectralcells.analysis.velocity_field`; ``--field pointwise``: of eq. 2's
velocity at every point, :func:`spectralcells.analysis.pointwise_velocity_field`, which
evaluates each frame again; ``--field voronoi``: the centre-of-mass velocities on
the cells' Voronoi cells, :func:`spectralcells.analysis.voronoi_velocity_field`, at
every frame of the series, for runs such as a sweep's that keep few ``phi`` frames;
a sweep's run is named ``<sweep>/<stem>`` in the table), the frames after ``--t-min`` (default
1000 time units after the relaxation) averaged, once as they are and once less each
frame's mean (the layer's drift, which keeps ``C_vv`` from falling to zero). Appends to
``runs/results/fig3_correlations.csv`` one row per run, field and radius (a run's
rows for the same field are replaced); ``runs/make_results.py`` draws
``runs/figures/fig3_correlations.png`` (the movies), ``fig3_lines.png`` (panels c-f) and
the tables from it.
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))
CSV = ROOT / "runs" / "results" / "fig3_correlations.csv"
FIGURES = ROOT / "runs" / "figures"
COLUMNS = ["run", "field", "model.velocity", "model.alpha", "model.zeta", "model.omega", "cells",
           "box", "t_min", "t_max", "frames", "r", "r_diameters", "C_vv", "C_ww",
           "C_vv_less_mean", "C_ww_less_mean"]


def run_name(path: Path) -> str:
    """A run's name in the table: the file's stem for a movie, ``<sweep>/<stem>`` for a
    sweep's run (``out/sweeps/<sweep>/seed=1_zeta=0.02.nc``), whose stems repeat."""
    return path.stem if path.parent.name == "movies" else f"{path.parent.name}/{path.stem}"


def rows_of(path: Path, t_min: float, field: str = "com", stride: int = 1) -> list[dict]:
    import xarray as xr

    from spectralcells import analysis
    from spectralcells.datasets import field_times

    with xr.open_dataset(path) as ds:
        params = lambda key: analysis.read_param(ds.attrs, key)  # noqa: E731
        # the velocity field once, correlated as it is and less each frame's mean
        L = analysis.box_size(ds)
        if field == "voronoi":       # every series frame, no phi needed
            c = analysis.correlations(ds, t_min, field="voronoi", stride=stride)
            c0 = analysis.correlations(ds, t_min, subtract_mean=True, field="voronoi",
                                       stride=stride)
            r, cvv, cww = c.r.values, c.C_vv.values, c.C_ww.values
            cvv0, cww0 = c0.C_vv.values, c0.C_ww.values
            times = ds.time.values[analysis.series_index(ds, t_min, stride)]
        else:
            if field == "pointwise":
                v = analysis.pointwise_velocity_field(ds, t_min, progress=True)
            else:
                v = analysis.velocity_field(ds, t_min)
            vel = np.stack([v.vx.values, v.vy.values], axis=1)
            w = analysis.vorticity(v, L).values
            r, cvv = analysis.radial_correlation(vel, L)
            _, cww = analysis.radial_correlation(w, L)
            _, cvv0 = analysis.radial_correlation(vel, L, subtract_mean=True)
            _, cww0 = analysis.radial_correlation(w, L, subtract_mean=True)
            times = ds.time.values[field_times(ds, t_min)]
        diameter = 2.0 * float(params("cells.radius"))
        common = {"run": run_name(path), "field": field, "model.velocity": params("model.velocity"),
                  "model.alpha": params("model.alpha"), "model.zeta": params("model.zeta"),
                  "model.omega": params("model.omega"), "cells": ds.sizes["cell"],
                  "box": f"{L[0]:g}", "t_min": f"{t_min:g}",
                  "t_max": f"{float(times.max()):g}", "frames": len(times)}
        return [dict(common, r=f"{x:g}", r_diameters=f"{x / diameter:.4g}",
                     C_vv=f"{a:.5g}", C_ww=f"{b:.5g}", C_vv_less_mean=f"{c:.5g}",
                     C_ww_less_mean=f"{d:.5g}")
                for x, a, b, c, d in zip(r, cvv, cww, cvv0, cww0)]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", type=Path, help="movie runs (netCDF with phi frames)")
    p.add_argument("--t-min", type=float, default=1000.0,
                   help="drop frames before this time (default 1000)")
    p.add_argument("--field", choices=("com", "pointwise", "voronoi"), default="com",
                   help="the velocity coarse-grained: the cells' centre-of-mass velocities "
                        "(com, default) or, for the local formulation, eq. 2's velocity "
                        "at every point (pointwise: each frame evaluated again), both on "
                        "the phi frames; voronoi: the centre-of-mass velocities on the "
                        "cells' Voronoi cells, at every frame of the series (runs "
                        "without phi frames, such as a sweep's)")
    p.add_argument("--stride", type=int, default=1,
                   help="with --field voronoi: every stride-th frame (default 1)")
    p.add_argument("--snapshot", action="store_true",
                   help="also draw each run's last frame, both velocity fields and their "
                        "vorticity (Fig. 3a, b), as runs/figures/fig3ab_<run>.png")
    a = p.parse_args(argv)
    if a.snapshot:
        from spectralcells import plotting

        for path in a.runs:
            out = plotting.fields_figure(path, FIGURES / f"fig3ab_{path.stem}.png",
                                         fields=("com", "pointwise"), every=8, dpi=60)
            print(f"wrote {out}")
    kept = []
    if CSV.exists():
        with open(CSV, newline="") as fh:
            kept = [dict(r, field=r.get("field") or "com") for r in csv.DictReader(fh)]
    new = [row for path in a.runs for row in rows_of(path, a.t_min, a.field, a.stride)]
    names = {(r["run"], r["field"]) for r in new}
    out = [r for r in kept if (r["run"], r["field"]) not in names] + new
    # by run and field, each run's radii in order: the file does not reorder on a rerun
    out.sort(key=lambda r: (r["field"] != "com", r["field"], r["run"]))
    from _common import write_rows

    write_rows(CSV, out, COLUMNS, lineterminator="\n")
    print(f"wrote {CSV} ({len(new)} rows from {len(a.runs)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
