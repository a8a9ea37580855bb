"""How much of the Vicsek order V_a is the layer's common drift: V_a of the cells'
velocities as they are and less the layer's mean velocity at each output time.

    .venv/bin/python runs/vicsek_drift.py out/sweeps/zeta_line_local/seed=1_zeta=0_mode=shape.nc ...

Prints, per run and over t >= --t-min (default 10000): the mean speed V, the mean
magnitude of the layer's mean velocity, V_a, and V_a with that mean removed.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def drift_report(path, t_min):
    import xarray as xr

    with xr.open_dataset(path) as ds:
        keep = ds.time.values >= t_min
        vx, vy = ds.vel_x.values[keep], ds.vel_y.values[keep]    # (time, cell)
    speed = np.hypot(vx, vy)
    mx, my = vx.mean(axis=1, keepdims=True), vy.mean(axis=1, keepdims=True)

    def vicsek(ux, uy):
        s = np.hypot(ux, uy)
        return float(np.hypot((ux / s).mean(axis=1), (uy / s).mean(axis=1)).mean())

    return {"V": float(speed.mean()), "drift": float(np.hypot(mx, my).mean()),
            "V_a": vicsek(vx, vy), "V_a_less_drift": vicsek(vx - mx, vy - my)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+")
    p.add_argument("--t-min", type=float, default=10000.0)
    a = p.parse_args(argv)
    for path in a.runs:
        r = drift_report(path, a.t_min)
        print(f"{path}: V {r['V']:.3g}, |mean v| {r['drift']:.3g}, V_a {r['V_a']:.3f}, "
              f"V_a less the mean {r['V_a_less_drift']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
