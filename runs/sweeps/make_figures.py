"""The figures and tables of runs/RESULTS.md, from the reduced sweeps.

    sh runs/sweeps/run_reduced.sh                 # the runs (out/sweeps/*_reduced/)
    .venv/bin/python runs/sweeps/make_figures.py  # -> runs/figures/*.png, tables on stdout
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import xarray as xr

from spectralcells import plotting

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "out" / "sweeps"
FIG = ROOT / "runs" / "figures"
SWEEPS = ("fig2c_shape", "fig2d_velocity", "zeta_line", "alpha_line_zeta0.06",
          "alpha_line_zeta0.005", "omega_line")
T_MIN = 200.0


def run(sweep, name):
    p = OUT / f"{sweep}_reduced" / f"{name}.nc"
    return p if p.exists() else None


def table(sweep):
    p = OUT / f"{sweep}_reduced" / "observables.nc"
    if not p.exists():
        print(f"\n{sweep}: no observables.nc yet")
        return
    ds = xr.load_dataset(p)
    meanings = ds.state.attrs["flag_meanings"].split()
    codes = list(ds.state.attrs["flag_values"])
    dims = [d for d in ds.state.dims if ds.sizes[d] > 1]
    print(f"\n### {sweep} (N = {ds.attrs.get('n_cells')}, t >= {ds.attrs.get('t_min')})\n")
    print("| " + " | ".join(dims) + " | rate | rate/cell | D | V | V_a | state |")
    print("|" + "---|" * (len(dims) + 6))
    flat = ds.squeeze(drop=True).stack(pt=dims) if len(dims) > 1 else ds.squeeze(drop=True)
    it = flat.pt.values if len(dims) > 1 else flat[dims[0]].values
    for k, key in enumerate(it):
        sel = flat.isel(pt=k) if len(dims) > 1 else flat.isel({dims[0]: k})
        keys = key if isinstance(key, tuple) else (key,)
        st = meanings[codes.index(int(sel.state))]
        print("| " + " | ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in keys)
              + f" | {float(sel.rearrangement_rate):.3g} | {float(sel.rearrangement_rate_per_cell):.3g}"
              f" | {float(sel.deformation):.3g} | {float(sel.speed):.3g} | {float(sel.vicsek):.3g}"
              f" | {st} |")


def main():
    FIG.mkdir(parents=True, exist_ok=True)
    for s in SWEEPS:
        for png in (OUT / f"{s}_reduced").glob("*.png"):
            shutil.copy(png, FIG / png.name)
            print(f"copied {png.name}")
    # Fig. 3: fields and correlations. The paper uses alpha = 0 (c,d) and zeta = 0 (e,f);
    # the nearest reduced runs are alpha = 0.01 and zeta = 0.005.
    liquid = run("zeta_line", "zeta=0.04_mode=shape_seed=1")
    if liquid:
        plotting.fields_figure(liquid, FIG / "fig3ab_fields.png")
    zr = {f"zeta = {z}": run("zeta_line", f"zeta={z}_mode=shape_seed=1") for z in (0.02, 0.04, 0.06)}
    if all(zr.values()):
        plotting.correlations_figure(zr, FIG / "fig3cd_correlations_zeta.png", t_min=T_MIN)
    ar = {f"alpha = {a}": run("alpha_line_zeta0.005", f"alpha={a}_mode=shape_seed=1")
          for a in (0.04, 0.08, 0.1)}
    if all(ar.values()):
        plotting.correlations_figure(ar, FIG / "fig3ef_correlations_alpha.png", t_min=T_MIN)
    # Fig. 4a,b: trajectories, jammed (polar force only) and liquid (inter-cellular only)
    for name, label in (("alpha=0.03_zeta=0_seed=1", "fig4a_trajectories_jammed"),
                        ("alpha=0_zeta=0.04_seed=1", "fig4b_trajectories_liquid")):
        p = run("fig2c_shape", name)
        if p:
            plotting.trajectories_figure(p, FIG / f"{label}.png", t_min=T_MIN)
    # a flocking snapshot and movie (the paper's movie 4 is alpha = 0.08, zeta = 0)
    flock = run("fig2d_velocity", "alpha=0.12_zeta=0_seed=1")
    if flock:
        plotting.snapshot(flock, FIG / "flocking_snapshot.png")
        plotting.movie(flock, FIG / "flocking.gif", fps=8, every=8, dpi=50)
    for s in SWEEPS:
        table(s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
