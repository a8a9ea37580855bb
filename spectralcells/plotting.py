"""Pictures of runs and sweeps.

- :func:`snapshot`: cells coloured, ``phi = 1/2`` outlines, red centre-of-mass velocity
  arrows (as in the paper's supplementary movies); :func:`movie`: the same as an MP4 or
  GIF of the run.
- :func:`fields_figure`: coarse-grained velocity and vorticity (Fig. 3a,b);
  :func:`correlations_figure`: their correlation functions (Fig. 3c-f);
  :func:`trajectories_figure`: unwrapped centre-of-mass paths (Fig. 4a,b).
- :func:`phase_diagram` and :func:`sweep_curves`: sweeps (Figs. 2c,d, 4c,d, 5, 6).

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
    """Index into ``ds.time`` of the last time with a complete ``phi`` frame (thinned
    output has fewer)."""
    from .analysis import field_times

    idx = field_times(ds)
    if idx.size == 0:
        raise ValueError("dataset has no phi frame")
    return int(idx[-1])


def _outline(ax, x, y, f, level=0.5):
    """The ``phi = level`` contour of one cell's field, drawn on the smallest block of
    rows and columns that holds the cell (the whole axis where it wraps around)."""
    rows = np.nonzero((f > 0.1 * level).any(axis=1))[0]
    cols = np.nonzero((f > 0.1 * level).any(axis=0))[0]
    if rows.size == 0:
        return

    def span(idx, size):
        if idx[0] == 0 and idx[-1] == size - 1:   # touches both edges: may wrap
            return slice(None)
        return slice(max(idx[0] - 1, 0), min(idx[-1] + 2, size))

    r, c = span(rows, y.size), span(cols, x.size)
    ax.contour(x[c], y[r], f[r, c], levels=[level], colors="k", linewidths=0.5, zorder=2)


def touching(owner, inside, n) -> np.ndarray:
    """``(n, n)`` bool: which cells touch, from the map of which cell owns each point
    (``owner``, ``(ny, nx)``) where a cell is present (``inside``): two cells touch when
    their regions meet at a side or corner of a grid point, across the periodic box's
    edges too."""
    adj = np.zeros((n, n), dtype=bool)
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        o2 = np.roll(owner, (-dy, -dx), axis=(0, 1))
        i2 = np.roll(inside, (-dy, -dx), axis=(0, 1))
        m = inside & i2 & (owner != o2)
        adj[owner[m], o2[m]] = True
    return adj | adj.T


def colour_cells(adjacency, ncolours: int = 20) -> np.ndarray:
    """A colour index per cell such that touching cells never share one: greedy
    colouring, most-connected cells first, each taking the least-used colour its
    neighbours do not have (so the palette is spread over the layer). A contact graph
    of cells in a plane needs few colours; should it need more than ``ncolours``, new
    indices beyond them are used (the caller's palette must then wrap to a second
    one)."""
    adjacency = np.asarray(adjacency, dtype=bool)
    n = adjacency.shape[0]
    colour = np.full(n, -1, dtype=np.int64)
    used = np.zeros(max(ncolours, n + 1), dtype=np.int64)
    for i in sorted(range(n), key=lambda i: (-int(adjacency[i].sum()), i)):
        taken = set(colour[adjacency[i] & (colour >= 0)].tolist())
        free = [c for c in range(ncolours) if c not in taken]
        if not free:   # beyond the palette: the first index no neighbour has
            free = [next(c for c in range(ncolours, n + 1) if c not in taken)]
        c = min(free, key=lambda c: (used[c], c))
        colour[i] = c
        used[c] += 1
    return colour


def _palette(k):
    """``k`` distinct RGB colours: tab20, then tab20b and tab20c."""
    import matplotlib.pyplot as plt

    cols = np.concatenate([plt.get_cmap(m)(np.arange(20))[:, :3]
                           for m in ("tab20", "tab20b", "tab20c")])
    return cols[np.arange(k) % len(cols)]


def draw_cells(ax, ds, time_index=None, arrows=True, arrow_scale=None):
    """Cells in colours that touching cells never share (:func:`colour_cells`), with
    ``phi = 1/2`` outlines and red centre-of-mass velocity arrows (as in the paper's
    supplementary movies)."""
    from .analysis import phi_frame

    k = last_field_index(ds) if time_index is None else time_index
    frame = phi_frame(ds, k)
    x, y = ds.x.values, ds.y.values
    n = ds.sizes["cell"]
    # cells are read a block at a time (a large layer's frame is cells x box values)
    block = max(1, (64 << 20) // (4 * x.size * y.size))
    best = np.full((y.size, x.size), -np.inf)
    owner = np.zeros((y.size, x.size), dtype=np.int64)
    for i0 in range(0, n, block):   # plotting, not a time step
        phi = frame.isel(cell=slice(i0, i0 + block)).values
        top = phi.max(axis=0)
        new = top > best
        best[new] = top[new]
        owner[new] = phi.argmax(axis=0)[new] + i0
        for f in phi:
            _outline(ax, x, y, f)
    strength = np.clip(best, 0, 1)
    # colours by the contact graph: with 58 cells on tab20's 20 colours at random,
    # neighbours could match
    index = colour_cells(touching(owner, best > 0.25, n), 20)
    colours = _palette(int(index.max()) + 1)[index]
    img = np.clip(colours[owner] * strength[..., None] + (1 - strength[..., None]), 0, 1)
    h = float(x[1] - x[0]) if x.size > 1 else 1.0
    extent = (x[0] - h / 2, x[-1] + h / 2, y[0] - h / 2, y[-1] + h / 2)
    ax.imshow(img, origin="lower", extent=extent, interpolation="bilinear", zorder=0)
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


def _agg():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, dpi=120):
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return Path(path)


# ----------------------------------------------------------------------------------------
# fields, correlations, trajectories

def draw_velocity(ax, v, every=3):
    """Speed ``|v(x)|`` as colour with arrows of one frame of
    :func:`spectralcells.analysis.velocity_field` (Fig. 3a)."""
    vx, vy = v.vx.values, v.vy.values
    x, y = v.x.values, v.y.values
    im = ax.pcolormesh(x, y, np.hypot(vx, vy), cmap="viridis", shading="nearest")
    sl = (slice(None, None, every), slice(None, None, every))
    ax.quiver(x[::every], y[::every], vx[sl], vy[sl], color="w", angles="xy", width=0.003)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title("velocity")
    return im


def draw_vorticity(ax, w):
    """One frame of :func:`spectralcells.analysis.vorticity` (Fig. 3b), symmetric colours."""
    lim = float(np.nanmax(np.abs(w.values))) or 1.0
    im = ax.pcolormesh(w.x.values, w.y.values, w.values, cmap="RdBu_r", vmin=-lim, vmax=lim,
                       shading="nearest")
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title("vorticity")
    return im


VELOCITY_FIELDS = {"com": "cells' centre-of-mass velocities",
                   "pointwise": "eq. 2's pointwise velocity"}


def fields_figure(ds_or_path, path, time_index=None, fields=("com",), every=3, dpi=120):
    """Velocity and vorticity fields of one frame (the last with ``phi`` by default),
    one row per velocity field in ``fields``: ``"com"``
    (:func:`spectralcells.analysis.velocity_field`) and, for the local formulation,
    ``"pointwise"`` (:func:`spectralcells.analysis.pointwise_velocity_field`);
    ``every``: one arrow per that many points; ``dpi`` of the PNG."""
    from .analysis import pointwise_velocity_field, velocity_field, vorticity

    plt = _agg()
    ds = _open(ds_or_path)
    k = last_field_index(ds) if time_index is None else time_index
    fig, axes = plt.subplots(len(fields), 2, figsize=(10, 4.4 * len(fields)), squeeze=False)
    for row, field in zip(axes, fields):
        make = pointwise_velocity_field if field == "pointwise" else velocity_field
        v = make(ds, time_index=k)
        w = vorticity(v).isel(time=0)
        fig.colorbar(draw_velocity(row[0], v.isel(time=0), every), ax=row[0], label="|v|")
        fig.colorbar(draw_vorticity(row[1], w), ax=row[1], label="w")
        if len(fields) > 1:
            for ax in row:
                ax.set_title(f"{ax.get_title()}: {VELOCITY_FIELDS[field]}", fontsize=9)
    fig.suptitle(f"t = {float(ds.time[k]):g}")
    return _save(fig, path, dpi=dpi)


def correlations_figure(runs, path, t_min=None, cell_diameter=8.0):
    """Vorticity-vorticity and velocity-velocity correlations (Fig. 3c-f) of several runs,
    ``runs = {label: dataset or path}``; ``r`` in cell diameters."""
    from .analysis import correlations

    plt = _agg()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for label, d in runs.items():
        ds = _open(d)
        c = correlations(ds, t_min)
        r = c.r.values / cell_diameter
        axes[0].plot(r, c.C_ww.values, label=label)
        axes[1].plot(r, c.C_vv.values, label=label)
    for ax, name in zip(axes, ("C_ww(r)", "C_vv(r)")):
        ax.axhline(0, color="0.6", lw=0.8)
        ax.set_xlabel(f"r / {cell_diameter:g} (cell diameters)")
        ax.set_ylabel(name)
        ax.legend(fontsize=7)
    return _save(fig, path)


def trajectories_figure(ds_or_path, path, t_min=None, t_max=None):
    """Unwrapped centre-of-mass trajectories (Fig. 4a,b), starting points as dots."""
    from .analysis import trajectories

    plt = _agg()
    ds = _open(ds_or_path)
    tr = trajectories(ds, t_min)
    if t_max is not None:
        tr = tr.sel(time=slice(None, t_max))
    fig, ax = plt.subplots(figsize=(5, 5))
    cmap = plt.get_cmap("tab20")
    for i in range(tr.sizes["cell"]):   # plotting, not a time step
        ax.plot(tr.x.values[:, i], tr.y.values[:, i], lw=0.8, color=cmap(i % 20))
        ax.plot(tr.x.values[0, i], tr.y.values[0, i], ".", color=cmap(i % 20), ms=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"trajectories, t = {float(tr.time[0]):g} to {float(tr.time[-1]):g}")
    return _save(fig, path)


def movie(ds_or_path, path, fps=10, every=1, dpi=90):
    """An MP4 (ffmpeg) or GIF (Pillow) of the frames that carry ``phi``, drawn like
    :func:`snapshot`. An ``.mp4`` path falls back to ``.gif`` when ffmpeg is missing;
    returns the path written."""
    plt = _agg()
    from matplotlib import animation

    ds = _open(ds_or_path)
    from .analysis import field_times

    frames = field_times(ds)[::every]
    path = Path(path)
    if path.suffix.lower() == ".mp4" and not animation.FFMpegWriter.isAvailable():
        path = path.with_suffix(".gif")
    writer = (animation.FFMpegWriter(fps=fps) if path.suffix.lower() == ".mp4"
              else animation.PillowWriter(fps=fps))
    fig, ax = plt.subplots(figsize=(5, 5 * float(ds.y.size) / float(ds.x.size) + 0.3))
    # one arrow scale for the whole movie, so speeds compare between frames
    s = np.hypot(ds.vel_x.values, ds.vel_y.values)
    scale = float(np.median(s)) / 3.0 or 1.0
    with writer.saving(fig, str(path), dpi):
        for k in frames:
            ax.clear()
            draw_cells(ax, ds, int(k), arrow_scale=scale)
            writer.grab_frame()
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------------------
# sweeps: phase diagrams and curves

STATE_STYLE = {   # code: (label, marker, colour), as in the paper's Fig. 2c,d
    0: ("jammed", "s", "tab:blue"),
    1: ("liquid", "o", "tab:orange"),
    2: ("flocking", "^", "tab:red"),
    -1: ("unknown", "x", "0.5"),
    -2: ("diverged", "X", "k"),
}


def _tick(v):
    return f"{v:g}" if isinstance(v, (float, int, np.number)) else str(v)


def _collapse(da, keep):
    """Mean over every dimension not in ``keep`` (seeds, usually)."""
    drop = [d for d in da.dims if d not in keep]
    return da.mean(drop) if drop else da


def phase_diagram(ds, path, x="alpha", y="zeta", panel=None, title=None):
    """State labels of a sweep over ``x`` and ``y`` (Fig. 2c,d), one panel per value of
    ``panel`` (e.g. the polarity mode). Other dimensions (seeds) are averaged: the label
    is recomputed from the seed-averaged rearrangement rate and Vicsek order. The colour
    behind each marker is the rearrangement rate."""
    from .analysis import state_label
    from .analysis import STATE_CODES

    plt = _agg()
    panels = list(ds[panel].values) if panel else [None]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8), squeeze=False)
    n_cells = int(ds.attrs.get("n_cells", 233))
    for ax, pv in zip(axes[0], panels):
        sub = ds.sel({panel: pv}) if panel else ds
        keep = (x, y)
        rate = _collapse(sub.rearrangement_rate, keep).transpose(y, x)
        va = _collapse(sub.vicsek, keep).transpose(y, x)
        raw = sub.state.transpose(y, x, ...) if set(sub.state.dims) == {x, y} else None
        xs, ys = sub[x].values, sub[y].values
        scaled = rate.values * 233.0 / n_cells
        # logarithmic: the jammed-liquid boundary (0.15) sits decades below the liquid
        from matplotlib.colors import LogNorm

        top = max(float(np.nanmax(scaled)) if np.isfinite(scaled).any() else 1.0, 0.2)
        im = ax.pcolormesh(np.arange(xs.size + 1) - 0.5, np.arange(ys.size + 1) - 0.5,
                           np.clip(scaled, 0.01, None), cmap="Greys", shading="flat",
                           norm=LogNorm(vmin=0.01, vmax=top), alpha=0.5)
        for j in range(ys.size):
            for i in range(xs.size):
                if raw is not None and int(raw.values[j, i]) == STATE_CODES["diverged"]:
                    code = STATE_CODES["diverged"]
                else:
                    code = STATE_CODES[state_label(float(rate.values[j, i]),
                                                   float(va.values[j, i]), n_cells)]
                label, marker, colour = STATE_STYLE[code]
                ax.scatter(i, j, marker=marker, color=colour, s=60, label=label,
                           edgecolors="k", linewidths=0.5)
        ax.set_xticks(range(xs.size), [_tick(v) for v in xs])
        ax.set_yticks(range(ys.size), [_tick(v) for v in ys])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(f"{panel} = {pv}" if panel else (title or ""))
        handles, labels = ax.get_legend_handles_labels()
        uniq = dict(zip(labels, handles))
        ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc="upper right", framealpha=0.8)
        fig.colorbar(im, ax=ax, label="rearrangement rate x 233/N", shrink=0.8)
    if title and panel:
        fig.suptitle(title)
    return _save(fig, path)


def sweep_curves(ds, path, x="zeta", ys=("rearrangement_rate", "deformation", "speed",
                                          "vicsek"), hue=None, title=None):
    """Observables of a sweep against ``x`` (Figs. 4c,d, 5, 6), one line per value of
    ``hue``; error bars are the spread (standard deviation) over the other dimensions
    (seeds), when there is more than one value."""
    plt = _agg()
    fig, axes = plt.subplots(1, len(ys), figsize=(3.6 * len(ys), 3.3), squeeze=False)
    hues = list(ds[hue].values) if hue else [None]
    for ax, name in zip(axes[0], ys):
        for hv in hues:
            da = ds[name].sel({hue: hv}) if hue else ds[name]
            keep = (x,)
            m = _collapse(da, keep)
            drop = [d for d in da.dims if d not in keep]
            err = da.std(drop) if drop and any(da.sizes[d] > 1 for d in drop) else None
            ax.errorbar(ds[x].values, m.values, yerr=None if err is None else err.values,
                        marker="o", ms=4, capsize=2, label=str(hv) if hue else None)
        ax.set_xlabel(x)
        ax.set_ylabel(name.replace("_", " ") + (f" [{ds[name].attrs['units']}]"
                                                 if ds[name].attrs.get("units") else ""))
        if name == "rearrangement_rate":
            n_cells = int(ds.attrs.get("n_cells", 233))
            ax.axhline(0.15 * n_cells / 233.0, color="0.5", ls=":", lw=1)
        if name == "vicsek":   # the flocking threshold, carried over to N cells
            n_cells = int(ds.attrs.get("n_cells", 233))
            ax.axhline(0.15 * np.sqrt(233.0 / n_cells), color="0.5", ls=":", lw=1)
        if hue:
            ax.legend(fontsize=7, title=hue, title_fontsize=7)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def _cmd(args):
    from .datasets import (check_time_index, finite, open_output, positive, read_errors,
                           writable_file)

    positive(args.fps, "--fps")
    positive(args.every, "--every")
    finite(args.t_min, "--t-min")
    stem = Path(args.dataset)
    # the figures go next to the dataset unless --out/--movie say where
    outs = {"png": args.out or str(stem.with_suffix(".png"))}
    if args.movie is not None:
        outs["movie"] = args.movie or str(stem.with_suffix(".mp4"))
    for key, p in outs.items():
        writable_file(p, "--movie" if key == "movie" else "--out")
    ds = open_output(args.dataset, need_phi=True)
    with ds, read_errors(args.dataset):
        k = check_time_index(ds, args.time_index)
        last = float(ds.time[-1])
        if args.trajectories and args.t_min is not None and args.t_min > last:
            from .scene import SceneError
            raise SceneError(f"--t-min {args.t_min:g} is after the last frame of "
                             f"{str(args.dataset)!r} (t = {last:g})")
        if args.movie is not None:
            out = movie(ds, outs["movie"], fps=args.fps, every=args.every)
            print(f"wrote {out}")
        if args.fields:
            out = fields_figure(ds, stem.with_name(stem.stem + "_fields.png"), time_index=k)
            print(f"wrote {out}")
        if args.trajectories:
            out = trajectories_figure(ds, stem.with_name(stem.stem + "_trajectories.png"),
                                      t_min=args.t_min)
            print(f"wrote {out}")
        if args.movie is None or args.out:
            snapshot(ds, outs["png"], time_index=k)
            print(f"wrote {outs['png']}")
    return 0


def add_parser(sub):
    p = sub.add_parser("plot", help="draw a snapshot (or a movie) of a run")
    p.add_argument("dataset", help="netCDF file written by spectralcells run")
    p.add_argument("--out", help="PNG path (default: next to the dataset)")
    p.add_argument("--time-index", type=int, default=None, help="frame index (default: last)")
    p.add_argument("--movie", nargs="?", const="", default=None, metavar="PATH",
                   help="write a movie of the run (MP4, or GIF when ffmpeg is missing; "
                        "default NAME.mp4)")
    p.add_argument("--fps", type=int, default=10, help="movie frames per second")
    p.add_argument("--every", type=int, default=1, help="movie: use every k-th phi frame")
    p.add_argument("--fields", action="store_true",
                   help="also write NAME_fields.png (velocity and vorticity)")
    p.add_argument("--trajectories", action="store_true",
                   help="also write NAME_trajectories.png (unwrapped paths)")
    p.add_argument("--t-min", type=float, default=None, help="trajectories start here")
    p.set_defaults(func=_cmd)
