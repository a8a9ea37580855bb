"""Initial configurations: the paper's random discs, given positions, or a saved frame.

Passive relaxation (the paper's confluence step) is run by
:func:`spectralcells.simulation.relax`, which uses these as its start.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .physics import minimum_image
from .scene import SceneError


def disc_fields(grid, centres, radii, lam, profile="tanh", dtype=np.float64):
    """``(cell, ny, nx)`` discs on the periodic grid.

    ``profile="tanh"``: the equilibrium interface ``(1 - tanh((r - r_i)/lam))/2`` of
    the Cahn-Hilliard energy; ``"sharp"``: 1 inside, 0 outside. Distances are minimum
    images, so discs wrap across the boundary."""
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(radii, dtype=float), (centres.shape[0],))
    out = np.empty((centres.shape[0],) + grid.shape, dtype=dtype)
    for i, ((cx, cy), r0) in enumerate(zip(centres, radii)):   # set-up only, not a step
        dx = minimum_image(grid.x - cx, grid.Lx)[None, :]
        dy = minimum_image(grid.y - cy, grid.Ly)[:, None]
        r = np.sqrt(dx * dx + dy * dy)
        out[i] = 0.5 * (1.0 - np.tanh((r - r0) / lam)) if profile == "tanh" else (r < r0)
    return out


def random_centres(n, size, min_distance, rng, max_tries_per_cell=2000):
    """``n`` uniformly random centres in the periodic box with all pairwise (minimum
    image) distances ``> min_distance``, by random sequential addition.

    Raises :class:`SceneError` when the count cannot be placed."""
    Lx, Ly = size
    d2 = min_distance * min_distance
    # Random sequential addition jams near 55 % coverage of the exclusion discs.
    jam = 0.547 * Lx * Ly / (math.pi * 0.25 * d2) if min_distance > 0 else math.inf
    hint = ("reduce cells.count or cells.min_distance, or enlarge domain.size")
    if n > jam:
        raise SceneError(
            f"cannot place {n} cells with centre distances > {min_distance:g} in a "
            f"{Lx:g}x{Ly:g} box (random placement jams near {int(jam)} cells): {hint}")
    pts = np.empty((n, 2))
    placed = 0
    tries = 0
    while placed < n:
        if tries > max_tries_per_cell * n:
            raise SceneError(
                f"placed only {placed} of {n} cells with centre distances > {min_distance:g} "
                f"in a {Lx:g}x{Ly:g} box after {tries} tries: {hint}")
        cand = rng.random(2) * (Lx, Ly)
        tries += 1
        if placed:
            dx = minimum_image(pts[:placed, 0] - cand[0], Lx)
            dy = minimum_image(pts[:placed, 1] - cand[1], Ly)
            if np.min(dx * dx + dy * dy) <= d2:
                continue
        pts[placed] = cand
        placed += 1
    return pts


def from_file(path, grid, count):
    """``(phi, theta, time)`` of the last frame of a dataset written by spectralcells."""
    import netCDF4

    p = Path(path)
    if not p.is_file():
        raise SceneError(f"cells.file {str(p)!r} does not exist")
    try:
        ds = netCDF4.Dataset(p, "r")
    except OSError as exc:
        raise SceneError(f"cells.file {str(p)!r} is not a readable netCDF file ({exc})") from None
    try:
        if "phi" not in ds.variables or "theta" not in ds.variables:
            raise SceneError(f"cells.file {str(p)!r} was not written by spectralcells "
                             "(no phi/theta variables)")
        phi_v = ds.variables["phi"]
        dims = tuple(phi_v.dimensions)
        if dims[1:] != ("cell", "y", "x") or dims[0] not in ("time", "time_phi") \
                or dims[0] not in ds.variables:
            raise SceneError(f"cells.file {str(p)!r}: phi has dimensions {phi_v.dimensions}, "
                             "expected (time, cell, y, x) or (time_phi, cell, y, x)")
        nt, nc, ny, nx = phi_v.shape
        if nc != count:
            raise SceneError(f"cells.file {str(p)!r} holds {nc} cells but cells.count = {count}")
        if (ny, nx) != grid.shape:
            raise SceneError(f"cells.file {str(p)!r} is on a {nx}x{ny} grid but the scene's "
                             f"grid is {grid.nx}x{grid.ny}")
        # the last frame that has fields (thinned output leaves gaps)
        for k in range(nt - 1, -1, -1):
            phi = np.ma.filled(phi_v[k], np.nan).astype(float)
            if np.all(np.isfinite(phi)):
                break
        else:
            raise SceneError(f"cells.file {str(p)!r} has no complete phi frame")
        time = float(ds.variables[dims[0]][k])
        if dims[0] == "time_phi":   # thinned fields: the series frame at the same time
            times = np.ma.filled(ds.variables["time"][:], np.nan)
            match = np.nonzero(times == time)[0]
            if match.size == 0:
                raise SceneError(f"cells.file {str(p)!r}: its last phi frame (t = {time:g}) "
                                 "has no frame of the series")
            k = int(match[0])
        theta = np.ma.filled(ds.variables["theta"][k], 0.0).astype(float)
    finally:
        ds.close()
    return phi, theta, time
