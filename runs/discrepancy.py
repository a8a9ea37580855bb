"""How the rearrangement rate depends on how it is measured, from the full-protocol runs.

    .venv/bin/python runs/discrepancy.py [SWEEP_DIR ...]   # -> runs/results/discrepancy.csv

For every finished run of the given sweep directories (default the shape rule's zeta
lines in out/sweeps/), the rate is recomputed from its neighbour record with one choice changed
at a time: the sampling interval (every 10, 20, 50, 100 time units), the neighbour
criterion (single thresholds 0.15 and 0.3 instead of the 0.3/0.15 hysteresis), and the
sampled stretch (t >= 2000, t >= 20000, instead of t >= 10000). Rows are averaged over
seeds (one row per formulation and zeta); the rate stays per unit time and for the
whole layer of 233 cells, so the paper's threshold is 0.15 in every column.
"""
from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from spectralcells import analysis as an  # noqa: E402
from spectralcells.scene import loads  # noqa: E402

VARIANTS = {                       # name: (t_min, on, off, stride)
    "rate": (10000, 0.3, 0.15, 1),
    "every_20": (10000, 0.3, 0.15, 2),
    "every_50": (10000, 0.3, 0.15, 5),
    "every_100": (10000, 0.3, 0.15, 10),
    "single_0.3": (10000, 0.3, 0.3, 1),
    "single_0.15": (10000, 0.15, 0.15, 1),
    "from_2000": (2000, 0.3, 0.15, 1),
    "from_20000": (20000, 0.3, 0.15, 1),
}


def run_rates(path: Path) -> dict:
    with xr.open_dataset(path) as ds:
        scene = loads(ds.attrs["scene_toml"])     # the run's own scene, overrides included
        out = {"model.velocity": scene.model.velocity, "model.zeta": scene.model.zeta,
               "seed": scene.seed}
        for name, (t_min, on, off, stride) in VARIANTS.items():
            nb = an.neighbours(ds, t_min, on, off, source="record", stride=stride)
            out[name] = an.rearrangement_rate(ds, neighbours_=nb)
    return out


# the shape rule's zeta lines at the caption's parameters (not the rule, box or D_pol
# controls, which would mix other factors into a row)
LINES = ("zeta_line", "zeta_line_local", "zeta_line_local_w48", "zeta_line_local_strong")


def main(argv=None):
    dirs = [Path(d) for d in (argv or sys.argv[1:])] or \
        [ROOT / "out" / "sweeps" / name for name in LINES]
    per = []
    for d in dirs:
        for p in sorted(d.glob("*.nc")):
            # .w32.nc: the runs a window of 48 replaced (zeta_line_w32.csv), kept aside
            if p.name.endswith((".part.nc", ".failed.nc", ".w32.nc")) \
                    or p.name == "observables.nc":
                continue
            per.append(run_rates(p))
            print(p.name, {k: round(v, 3) for k, v in per[-1].items() if k in VARIANTS},
                  flush=True)
    groups = defaultdict(list)
    for r in per:
        groups[(r["model.velocity"], r["model.zeta"])].append(r)
    out = ROOT / "runs" / "results" / "discrepancy.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model.velocity", "model.zeta", "seeds"] + list(VARIANTS))
        for (vel, zeta), rs in sorted(groups.items()):
            w.writerow([vel, f"{zeta:g}", len(rs)]
                       + [f"{np.mean([r[k] for r in rs]):.4g}" for k in VARIANTS])
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
