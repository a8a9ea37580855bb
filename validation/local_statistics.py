"""Long-run statistics of the pointwise formulation against dt and scheme.

    python validation/local_statistics.py local 0.03 0.125,0.25,0.5,1.0 sbdf1
    python validation/local_statistics.py local 0.03 0.25,0.5,1.0 sbdf2
    python validation/local_statistics.py local 0.03 1.0,2.0 sbdf2 0.5   # stabiliser S

The paper's monolayer (233 cells, 108 x 108) on windows of 32, relaxed for 500, then
500 time units at ``zeta`` (second argument), ``alpha = omega = 0.01``, ``J_pol = 0.12``,
shape polarity; rate, D, V, V_a sampled every 10 over t = 100-500 and the final mean area and
free energy, one line per dt. The optional fifth argument is ``numerics.stabiliser``.
Each run's row replaces the row of the same setting in results/local_statistics.csv
(docs/numerics.md's table of the stabiliser's statistics is generated from it).
"""
import csv
import sys
import time
from pathlib import Path

import numpy as np
import xarray as xr

from spectralcells import analysis as an, scene as sc
from spectralcells.guards import SimulationDiverged
from spectralcells.runner import run_scene

CSV = Path(__file__).resolve().parent / "results" / "local_statistics.csv"
KEY = ("velocity", "scheme", "stabiliser", "zeta", "dt")


def record(row):
    """Replace the row of ``row``'s setting in :data:`CSV` (or add it)."""
    rows = list(csv.DictReader(open(CSV, newline=""))) if CSV.is_file() else []
    key = tuple(str(row[k]) for k in KEY)
    rows = [r for r in rows if tuple(r[k] for k in KEY) != key] + [
        {k: str(v) for k, v in row.items()}]
    with open(CSV, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(row))
        w.writeheader()
        w.writerows(rows)


def main(argv):
    vel, zeta = argv[0], float(argv[1])
    dts = [float(x) for x in argv[2].split(",")]
    scheme = argv[3] if len(argv) > 3 else "sbdf1"
    S = float(argv[4]) if len(argv) > 4 else 0.0
    for dt in dts:
        s = sc.loads("", {"domain.size": [108, 108], "cells.count": 233, "cells.relax": 500,
                          "time.dt": dt, "time.duration": 500, "seed": 1,
                          "model.velocity": vel, "model.zeta": zeta, "model.alpha": 0.01,
                          "model.omega": 0.01, "model.polarity.J_pol": 0.12,
                          "numerics.window": 32, "time.output_interval": 10,
                          "output.field_every": 100, "time.scheme": scheme,
                          "numerics.stabiliser": S})
        out = f"out/local_statistics_{vel}_{scheme}_{dt:g}_S{S:g}.nc"
        t = time.perf_counter()
        try:
            run_scene(s, out, force=True, progress=False, png=False, quiet=True)
        except SimulationDiverged as e:
            print(f"{vel} {scheme} zeta={zeta} dt={dt}: FAILED {e}", flush=True)
            nan = "nan"
            record(dict(velocity=vel, scheme=scheme, stabiliser=f"{S:g}", zeta=f"{zeta:g}",
                        dt=f"{dt:g}", rearrangement_rate=nan, deformation=nan, speed=nan,
                        vicsek=nan, area=nan, free_energy=nan,
                        wall_s=f"{time.perf_counter() - t:.1f}",
                        status=str(e).split(":")[0] + (" (relaxation)" if "relaxation" in
                                                        str(e) else "")))
            continue
        r = an.summary(out, t_min=100)
        with xr.open_dataset(out) as ds:
            area = float(ds.area.isel(time=-1).mean()) / (np.pi * 16)
            F = float(ds.free_energy[-1])
        wall = time.perf_counter() - t
        record(dict(velocity=vel, scheme=scheme, stabiliser=f"{S:g}", zeta=f"{zeta:g}",
                    dt=f"{dt:g}", rearrangement_rate=f"{r['rearrangement_rate']:.4g}",
                    deformation=f"{r['deformation']:.4g}", speed=f"{r['speed']:.4g}",
                    vicsek=f"{r['vicsek']:.4g}", area=f"{area:.4f}", free_energy=f"{F:.2f}",
                    wall_s=f"{wall:.1f}", status="ran"))
        print(f"{vel} {scheme} S={S:g} zeta={zeta} dt={dt}: {wall:.0f} s "
              f"rate={r['rearrangement_rate']:.3g} D={r['deformation']:.3f} "
              f"V={r['speed']:.4g} Va={r['vicsek']:.3f} area={area:.4f} F={F:.2f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
