"""Pictures of runs: snapshots of the cells with their velocities.

matplotlib is an optional dependency (``pip install spectralcells[plot]``); it is
imported only when a picture is drawn.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _open(ds_or_path):
    import xarray as xr

    if isinstance(ds_or_path, (str, Path)):
        return xr.open_dataset(ds_or_path)
    return ds_or_path


def last_field_index(ds) -> int:
    """Index of the last time with a complete ``phi`` frame (thinned output has gaps)."""
    ok = np.isfinite(ds.phi.isel(cell=0, y=0, x=0).values)
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        raise ValueError("dataset has no phi frame")
    return int(idx[-1])


def draw_cells(ax, ds, time_index=None, arrows=True, arrow_scale=None):
    """Cells coloured by index with ``phi = 1/2`` outlines and red centre-of-mass
    velocity arrows (as in the paper's supplementary movies)."""
    import matplotlib.pyplot as plt

    k = last_field_index(ds) if time_index is None else time_index
    phi = ds.phi.isel(time=k).values            # (cell, y, x)
    x, y = ds.x.values, ds.y.values
    n = phi.shape[0]
    owner = np.argmax(phi, axis=0)
    strength = np.clip(np.max(phi, axis=0), 0, 1)
    rng = np.random.default_rng(1)
    colours = plt.get_cmap("tab20")(rng.permutation(n) % 20)[:, :3]
    img = np.clip(colours[owner] * strength[..., None] + (1 - strength[..., None]), 0, 1)
    h = float(x[1] - x[0]) if x.size > 1 else 1.0
    extent = (x[0] - h / 2, x[-1] + h / 2, y[0] - h / 2, y[-1] + h / 2)
    ax.imshow(img, origin="lower", extent=extent, interpolation="bilinear")
    for i in range(n):   # plotting, not a time step
        ax.contour(x, y, phi[i], levels=[0.5], colors="k", linewidths=0.5)
    if arrows and "vel_x" in ds:
        cx, cy = ds.com_x.isel(time=k).values, ds.com_y.isel(time=k).values
        vx, vy = ds.vel_x.isel(time=k).values, ds.vel_y.isel(time=k).values
        if arrow_scale is None:   # a typical cell's arrow spans about 3 length units
            typical = np.median(np.hypot(vx, vy))
            arrow_scale = typical / 3.0 if typical > 0 else 1.0
        ax.quiver(cx, cy, vx, vy, color="red", angles="xy", scale_units="xy",
                  scale=arrow_scale, width=0.003)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"t = {float(ds.time[k]):g}")
    return ax


def snapshot(ds_or_path, path, time_index=None, dpi=120):
    """Write a PNG snapshot of one frame (the last complete one by default)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ds = _open(ds_or_path)
    try:
        fig, ax = plt.subplots(figsize=(6, 6 * float(ds.y.size) / float(ds.x.size) + 0.3))
        draw_cells(ax, ds, time_index)
        fig.tight_layout()
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
    finally:
        if isinstance(ds_or_path, (str, Path)):
            ds.close()
    return Path(path)


def _cmd(args):
    out = args.out or str(Path(args.dataset).with_suffix(".png"))
    snapshot(args.dataset, out, time_index=args.time_index)
    print(f"wrote {out}")
    return 0


def add_parser(sub):
    p = sub.add_parser("plot", help="draw a snapshot of a run")
    p.add_argument("dataset", help="netCDF file written by spectralcells run")
    p.add_argument("--out", help="PNG path (default: next to the dataset)")
    p.add_argument("--time-index", type=int, default=None, help="frame index (default: last)")
    p.set_defaults(func=_cmd)
