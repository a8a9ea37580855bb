"""Fig. 4a, b of the paper: cell trajectories in a jammed and in a liquid layer, in both
formulations, at the paper's size.

    .venv/bin/python runs/fig4ab.py          # runs what is missing, then the figure
    .venv/bin/python runs/fig4ab.py --plot   # the figure and CSV from existing runs only

The caption: "(a) the jammed state with omega = 0.005, alpha = 0.02, zeta = 0.00 and
(b) the liquid state with omega = 0.005, alpha = 0.00, zeta = 0.04. Trajectories are
followed for 2100 time steps [...] case shape". The paper's 233 cells in 108 x 108,
relaxed 2000; we read "2100 time steps" as 2100 time units (the caption's other
figures count in time units) and follow the trajectories over t = 2000-4100 of the
active phase, after a transient of 2000. Rigid cells (``model.velocity = "cell"``,
SBDF1 at dt = 1) and the paper's eq. 2 read literally (``"local"``, SBDF2, dt = 1;
dt = 0.5 at zeta = 0.04, which stops at dt = 1: runs/sweeps/zeta_line_local_strong.toml),
windows of 48 (cells at zeta = 0.04 outgrow 32). Writes runs/figures/fig4ab.png and
runs/results/fig4ab.csv (one row per run: observables over the followed stretch and
the mean net displacement, in cell diameters, over it).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))
OUT = ROOT / "out" / "fig4ab"
T0, T1 = 2000.0, 4100.0
CASES = {"jammed": {"model.alpha": 0.02, "model.zeta": 0.0},
         "liquid": {"model.alpha": 0.0, "model.zeta": 0.04}}
FORMULATIONS = {"cell": {"model.velocity": "cell", "time.scheme": "sbdf1", "time.dt": 1.0},
                "local": {"model.velocity": "local", "time.scheme": "sbdf2", "time.dt": 1.0}}
BASE = {"domain.size": [108, 108], "cells.count": 233, "cells.relax": 2000, "seed": 1,
        "time.duration": T1, "time.output_interval": 10, "output.field_every": 1000,
        "model.omega": 0.005, "model.polarity.mode": "shape",
        "numerics.window": 48}


def scene_for(velocity, case):
    from spectralcells import scene as sc

    over = {**BASE, **FORMULATIONS[velocity], **CASES[case]}
    if velocity == "local" and CASES[case]["model.zeta"] >= 0.04:
        over["time.dt"] = 0.5
    return sc.loads("", over, name=f"fig4ab-{velocity}-{case}")


def run_missing():
    from spectralcells.runner import run_scene

    OUT.mkdir(parents=True, exist_ok=True)
    for velocity in FORMULATIONS:
        for case in CASES:
            path = OUT / f"{velocity}_{case}.nc"
            if path.exists():
                continue
            print(f"running {path.name}", flush=True)
            run_scene(scene_for(velocity, case), path, force=True, progress=False, png=False,
                      quiet=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--plot", action="store_true", help="no runs: plot what exists")
    a = p.parse_args(argv)
    if not a.plot:
        run_missing()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import xarray as xr

    from spectralcells import analysis as an

    fig, axes = plt.subplots(2, 2, figsize=(8, 8))
    rows = []
    for r, velocity in enumerate(FORMULATIONS):
        for c, case in enumerate(CASES):
            ax = axes[r, c]
            path = OUT / f"{velocity}_{case}.nc"
            if not path.exists():
                ax.set_title(f"{velocity}, {case}: not run")
                continue
            with xr.open_dataset(path) as ds:
                ds = ds.sel(time=slice(T0, T1))
                tr = an.trajectories(ds)
                x, y = tr.x.values, tr.y.values
                s = an.summary(path, t_min=T0)
                R = float(ds.attrs["cells_radius"])
            net = np.hypot(x[-1] - x[0], y[-1] - y[0]) / (2 * R)
            for i in range(x.shape[1]):
                ax.plot(x[:, i], y[:, i], lw=0.6)
            ax.set_aspect("equal")
            ax.set_xlim(-10, 118)
            ax.set_ylim(-10, 118)
            ax.set_title(f"{velocity}: {case} (alpha = {CASES[case]['model.alpha']:g}, "
                         f"zeta = {CASES[case]['model.zeta']:g})\nrate {s['rearrangement_rate']:.3g}, "
                         f"net displacement {net.mean():.2f} diameters", fontsize=8)
            rows.append({"model.velocity": velocity, "case": case,
                         "model.alpha": CASES[case]["model.alpha"],
                         "model.zeta": CASES[case]["model.zeta"], "model.omega": 0.005,
                         "t_from": T0, "t_to": T1,
                         "rearrangement_rate": f"{s['rearrangement_rate']:.4g}",
                         "deformation": f"{s['deformation']:.4g}", "speed": f"{s['speed']:.4g}",
                         "vicsek": f"{s['vicsek']:.4g}", "state": s["state"],
                         "net_displacement_diameters": f"{net.mean():.4g}",
                         "max_net_displacement_diameters": f"{net.max():.4g}"})
    fig.suptitle("Fig. 4a, b: trajectories over t = 2000-4100, 233 cells, omega = 0.005, "
                 "shape rule", fontsize=9)
    fig.tight_layout()
    png = ROOT / "runs" / "figures" / "fig4ab.png"
    fig.savefig(png, dpi=90)
    print(f"wrote {png}")
    if rows:
        from _common import write_rows

        path = write_rows(ROOT / "runs" / "results" / "fig4ab.csv", rows, lineterminator="\n")
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
