"""Long-run statistics of the pointwise formulation against dt and scheme.

    python validation/local_statistics.py local 0.03 0.125,0.25,0.5,1.0 sbdf1
    python validation/local_statistics.py local 0.03 0.25,0.5,1.0 sbdf2

The paper's monolayer (233 cells, 108 x 108) on windows of 32, relaxed for 500, then
500 time units at ``zeta`` (second argument), ``alpha = omega = 0.01``, ``J_pol = 0.12``,
shape polarity; rate, D, V, V_a sampled over t = 100-500 and the final mean area and
free energy, one line per dt (docs/numerics.md quotes them).
"""
import sys
import time

import numpy as np
import xarray as xr

from spectralcells import analysis as an, scene as sc
from spectralcells.guards import SimulationDiverged
from spectralcells.runner import run_scene


def main(argv):
    vel, zeta = argv[0], float(argv[1])
    dts = [float(x) for x in argv[2].split(",")]
    scheme = argv[3] if len(argv) > 3 else "sbdf1"
    for dt in dts:
        s = sc.loads("", {"domain.size": [108, 108], "cells.count": 233, "cells.relax": 500,
                          "time.dt": dt, "time.duration": 500, "seed": 1,
                          "model.velocity": vel, "model.zeta": zeta, "model.alpha": 0.01,
                          "model.omega": 0.01, "model.polarity.J_pol": 0.12,
                          "numerics.window": 32, "time.output_interval": 5,
                          "output.field_every": 100, "time.scheme": scheme})
        out = f"out/local_statistics_{vel}_{scheme}_{dt:g}.nc"
        t = time.perf_counter()
        try:
            run_scene(s, out, force=True, progress=False, png=False, quiet=True)
        except SimulationDiverged as e:
            print(f"{vel} {scheme} zeta={zeta} dt={dt}: FAILED {e}", flush=True)
            continue
        r = an.summary(out, t_min=100)
        with xr.open_dataset(out) as ds:
            area = float(ds.area.isel(time=-1).mean()) / (np.pi * 16)
            F = float(ds.free_energy[-1])
        print(f"{vel} {scheme} zeta={zeta} dt={dt}: {time.perf_counter() - t:.0f} s "
              f"rate={r['rearrangement_rate']:.3g} D={r['deformation']:.3f} "
              f"V={r['speed']:.4g} Va={r['vicsek']:.3f} area={area:.4f} F={F:.2f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
