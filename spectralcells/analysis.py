"""The paper's observables on datasets written by ``spectralcells run``.

Every function takes an ``xarray.Dataset`` (or a path) with the variables of
:class:`spectralcells.observers.NetCDFWriter` and a ``t_min`` that drops the transient
(the paper samples after t = 10000). The same functions are on the ``ds.cells``
accessor: ``ds.cells.vicsek(t_min=100)``.

Observables (Zhang et al. 2020, section 3):

- neighbours and the **rearrangement rate** (Fig. 4c,d), from the overlaps
  ``int phi_i^2 phi_j^2``: the contact record a run writes at every frame
  (:mod:`spectralcells.contacts`), or the stored ``phi`` frames;
- **deformation** ``D = <sqrt(D_xx^2 + D_xy^2)>_{i,t}`` (section 3.3);
- **speed** ``V = <|v_i|>_{i,t}`` and the **Vicsek order parameter**
  ``V_a = <|sum_i v_i/|v_i|| / N>_t`` (section 3.4);
- the coarse-grained **velocity field** ``v(x) = sum_i phi_i v_i / sum_i phi_i``, its
  **vorticity**, and their radially averaged **correlation functions** (Fig. 3);
- **trajectories** unwrapped across the periodic boundary (Fig. 4a,b);
- a **state label**: jammed, liquid or flocking (Fig. 2c,d).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .datasets import field_times  # noqa: F401  (part of the analysis API)
from .ncattrs import read_param

STATES = ("jammed", "liquid", "flocking")
#: integer codes of the state labels in a sweep's ``observables.nc`` (``flag_values``)
STATE_CODES = {"jammed": 0, "liquid": 1, "flocking": 2, "unknown": -1, "diverged": -2}

#: the paper's system: 233 cells. Its thresholds for the state label are for that many
#: cells; :func:`state_label` carries them over to other sizes.
PAPER_CELLS = 233


def _open(ds_or_path):
    import xarray as xr

    if isinstance(ds_or_path, (str, Path)):
        return xr.open_dataset(ds_or_path)
    return ds_or_path


def _after(da, t_min):
    if t_min is None or t_min <= float(da.time[0]):
        return da
    return da.sel(time=slice(float(t_min), None))


def box_size(ds) -> tuple[float, float]:
    """``(Lx, Ly)`` of the periodic box, from the attributes or the coordinates."""
    size = read_param(ds.attrs, "domain.size")
    if size is not None:
        Lx, Ly = np.broadcast_to(np.asarray(size, float), (2,))
        return float(Lx), float(Ly)
    h = float(ds.x[1] - ds.x[0])
    return ds.x.size * h, ds.y.size * h


def phi_frame(ds, it: int):
    """``phi`` ``(cell, y, x)`` at index ``it`` of ``ds.time`` (one of
    :func:`field_times`), on whichever time coordinate the file keeps it."""
    if "time_phi" in ds.phi.dims:
        j = np.nonzero(ds.time_phi.values == ds.time.values[it])[0]
        if j.size == 0:
            raise ValueError(f"frame {it} (t = {float(ds.time[it]):g}) has no phi")
        return ds.phi.isel(time_phi=int(j[0]))
    return ds.phi.isel(time=it)


# ----------------------------------------------------------------------------------------
# per-cell series: deformation, speed, Vicsek

def deformation(ds, t_min=None) -> float:
    """``D = <sqrt(D_xx^2 + D_xy^2)>`` over cells and times ``>= t_min`` (section 3.3)."""
    d = np.hypot(_after(ds.D_xx, t_min), _after(ds.D_xy, t_min))
    return float(d.mean())


def speed(ds, t_min=None) -> float:
    """``V = <|v_i|>`` over cells and times, centre-of-mass velocities (section 3.4)."""
    return float(np.hypot(_after(ds.vel_x, t_min), _after(ds.vel_y, t_min)).mean())


def vicsek_series(ds, t_min=None):
    """``|sum_i v_i/|v_i|| / N`` at each time, a DataArray over ``time``; cells at rest
    (``|v_i| = 0``) do not count in the sum or in ``N``."""
    vx, vy = _after(ds.vel_x, t_min), _after(ds.vel_y, t_min)
    s = np.hypot(vx, vy)
    moving = s > 0
    ux = (vx / s.where(moving)).sum("cell")
    uy = (vy / s.where(moving)).sum("cell")
    n = moving.sum("cell")
    out = np.hypot(ux, uy) / n.where(n > 0)
    out.name = "vicsek"
    out.attrs = {"long_name": "Vicsek order parameter |sum v_i/|v_i|| / N", "units": "1"}
    return out


def vicsek(ds, t_min=None) -> float:
    """``V_a = <|sum_i v_i/|v_i|| / N>_t`` (section 3.4): 1 when all cells move the same
    way, about ``1/sqrt(N)`` for random directions."""
    return float(vicsek_series(ds, t_min).mean())


def trajectories(ds, t_min=None):
    """Centre-of-mass trajectories unwrapped across the periodic boundary (Fig. 4a,b).

    The stored ``com_x, com_y`` lie in ``[0, L)``; a step between frames is taken as the
    minimum image, so the frames must be closer in time than it takes a cell to cross
    half the box. Returns a Dataset with ``x, y (time, cell)`` starting at the stored
    positions of the first frame."""
    import xarray as xr

    Lx, Ly = box_size(ds)
    out = {}
    for name, L in (("com_x", Lx), ("com_y", Ly)):
        c = _after(ds[name], t_min)
        v = c.values
        d = np.diff(v, axis=0)
        d = (d + 0.5 * L) % L - 0.5 * L
        u = np.concatenate([v[:1], v[:1] + np.cumsum(d, axis=0)], axis=0)
        out[name[-1]] = (("time", "cell"), u, {"long_name": f"unwrapped centre of mass {name[-1]}",
                                               "units": "length"})
    c = _after(ds.com_x, t_min)
    return xr.Dataset(out, coords={"time": c.time, "cell": c.cell})


def mean_square_displacement(ds, t_min=None):
    """``<|r_i(t) - r_i(t_0)|^2>_i`` from the unwrapped trajectories, over ``time``."""
    tr = trajectories(ds, t_min)
    dx, dy = tr.x - tr.x.isel(time=0), tr.y - tr.y.isel(time=0)
    msd = (dx * dx + dy * dy).mean("cell")
    msd.name = "msd"
    return msd


# ----------------------------------------------------------------------------------------
# neighbours and rearrangements

def contact_lengths(phi, dA=1.0, lam=1.5):
    """Contact lengths ``l_ij = (12/lam) int phi_i^2 phi_j^2`` of one frame, ``(cell, cell)``
    with a zero diagonal.

    Across a straight equilibrium interface ``phi_i = 1 - phi_j = (1 + tanh(n/lam))/2``,
    ``int phi_i^2 phi_j^2 dn = lam/12``, so ``l_ij`` would be the length of the shared
    boundary if the two interfaces overlapped fully. The repulsion ``kappa`` keeps them
    partly apart: in a relaxed 58-cell monolayer (R = 4, hexagon sides near 4.4) the
    values of touching pairs are 0.3 - 2, those of non-touching pairs below 0.01, with
    few in between."""
    p2 = np.asarray(phi, dtype=np.float64)
    p2 = (p2 * p2).reshape(p2.shape[0], -1)
    c = (p2 @ p2.T) * (dA * 12.0 / lam)
    np.fill_diagonal(c, 0.0)
    return c


@dataclass(frozen=True)
class Neighbours:
    """The neighbour graph over a run's sampling times: ``changes[k, i]`` is True when
    cell ``i``'s neighbour set at ``time[k + 1]`` differs from that at ``time[k]``;
    ``number[k, i]`` is its number of neighbours at ``time[k]``. ``source`` says what
    it was computed from: ``"record"`` (the contact record written during the run,
    :mod:`spectralcells.contacts`) or ``"phi"`` (the stored fields)."""

    time: np.ndarray
    changes: np.ndarray
    number: np.ndarray
    source: str = "phi"

    def changed(self) -> np.ndarray:
        """``(frame - 1, cell)``: True where a cell's neighbour set differs from the
        previous frame's."""
        return self.changes

    def counts(self) -> np.ndarray:
        """Number of neighbours of each cell, ``(frame, cell)``."""
        return self.number


def _pairs_of_phi(ds, idx, lam, h):
    """``(i, j, l)`` of every pair at the ``phi`` frames ``idx`` (full integrals)."""
    for it in idx:   # one frame at a time: frames do not fit in memory together
        c = contact_lengths(phi_frame(ds, int(it)).values, h * h, lam)
        i, j = np.nonzero(np.triu(c > 0, k=1))
        yield i, j, c[i, j]


def _graph(pairs, n, on, off):
    """Neighbour changes and counts from per-frame ``(i, j, l)`` pairs, with the
    hysteresis of :func:`neighbours`; pairs are kept as sorted keys ``i n + j``, so the
    cost grows with the contacts, not with ``cells^2``."""
    changes, number = [], []
    prev = None
    for i, j, l in pairs:
        i = np.asarray(i, np.int64)
        j = np.asarray(j, np.int64)
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        key = lo * n + hi
        strong = np.unique(key[l > on])
        if prev is None:
            adj = strong
        else:
            band = np.unique(key[l >= off])
            adj = np.union1d(strong, np.intersect1d(prev, band, assume_unique=True))
            flip = np.setxor1d(prev, adj, assume_unique=True)
            ch = np.zeros(n, bool)
            ch[flip // n] = True
            ch[flip % n] = True
            changes.append(ch)
        number.append(np.bincount(adj // n, minlength=n) + np.bincount(adj % n, minlength=n))
        prev = adj
    changes = np.array(changes, bool).reshape(-1, n)
    return changes, np.array(number, np.int64).reshape(-1, n)


def neighbours(ds, t_min=None, on=0.3, off=0.15, source="auto", stride=1) -> Neighbours:
    """Neighbour sets at every sampling time at and after ``t_min``.

    Two cells become neighbours when their contact length :func:`contact_lengths`
    exceeds ``on`` (default 0.3, the lower edge of the touching pairs of a relaxed
    monolayer) and stop being neighbours when it drops below ``off`` (default 0.15); in
    between they keep their previous state. The band keeps a contact that fluctuates
    around one threshold from counting as repeated rearrangements; ``off = on`` is a
    single threshold.

    ``source``: ``"record"`` reads the contact record written during the run (every
    output time; needs ``off >= contact_min`` of the run), ``"phi"`` computes the
    contacts from the stored ``phi`` frames, ``"auto"`` (default) the record when the
    file has one and the thresholds allow it, else ``phi``. ``stride = k`` uses every
    k-th sampling time only (to measure how the rate depends on the interval)."""
    from . import contacts

    if off > on:
        raise ValueError(f"neighbour threshold off = {off} must not exceed on = {on}")
    if source not in ("auto", "record", "phi"):
        raise ValueError(f"source = {source!r}: use auto, record or phi")
    n = ds.sizes["cell"]
    cmin = float(ds.attrs.get("contact_min", np.inf))
    has_record = "contact_start" in ds
    if source == "record" and not has_record:
        raise ValueError("dataset has no contact record (run with output.contacts = true)")
    if source == "record" and off < cmin:
        raise ValueError(f"off = {off} is below the record's contact_min = {cmin:g}: "
                         "the record lacks the weaker contacts; use source='phi'")
    if source == "record" or (source == "auto" and has_record and off >= cmin):
        t, frames = contacts.read(ds, t_min)
        t, frames = t[::stride], frames[::stride]
        changes, number = _graph(frames, n, on, off)
        return Neighbours(time=t, changes=changes, number=number, source="record")
    idx = field_times(ds, t_min)[::stride]
    lam = float(read_param(ds.attrs, "model.lam", 1.5))
    h = float(ds.x[1] - ds.x[0]) if ds.x.size > 1 else 1.0
    changes, number = _graph(_pairs_of_phi(ds, idx, lam, h), n, on, off)
    return Neighbours(time=ds.time.values[idx], changes=changes, number=number, source="phi")


def rearrangement_rate(ds, t_min=None, on=0.3, off=0.15, neighbours_=None,
                       source="auto") -> float:
    """Mean number of cells that change neighbours per unit time (the paper's Fig. 4c,d).

    Between consecutive ``phi`` frames ``t_k, t_{k+1}`` a cell counts once when its
    neighbour set changed; the counts are summed and divided by ``t_last - t_first``.
    The sampling interval enters in two ways: a cell that changes and changes back
    within one interval is not counted, and several changes of one cell within an
    interval count once. So the rate is a lower bound that converges as the interval
    shrinks below the lifetime of a contact; compare rates measured with the same
    interval. The rate is extensive (it counts cells of the whole layer); divide by
    the number of cells for a rate per cell."""
    nb = neighbours(ds, t_min, on, off, source) if neighbours_ is None else neighbours_
    if nb.time.size < 2:
        raise ValueError("need at least two sampling times after t_min for a rearrangement "
                         "rate (phi frames or a contact record)")
    return float(nb.changed().sum() / (nb.time[-1] - nb.time[0]))


# ----------------------------------------------------------------------------------------
# coarse-grained fields and correlations

def velocity_field(ds, t_min=None, time_index=None):
    """Coarse-grained velocity ``v(x) = sum_i phi_i v_i / sum_i phi_i`` (Fig. 3a) at the
    field frames, a Dataset with ``vx, vy (time, y, x)``. ``time_index`` picks one
    frame (an index into ``ds.time``)."""
    idx = field_times(ds, t_min) if time_index is None else np.atleast_1d(time_index)
    vx = np.empty((len(idx), ds.sizes["y"], ds.sizes["x"]))
    vy = np.empty_like(vx)
    for k, it in enumerate(idx):
        phi = np.clip(phi_frame(ds, int(it)).values.astype(np.float64), 0.0, None)
        s = phi.sum(axis=0)
        s = np.where(s > 1e-12, s, np.inf)
        vx[k] = np.einsum("i,ijk->jk", ds.vel_x.isel(time=int(it)).values, phi) / s
        vy[k] = np.einsum("i,ijk->jk", ds.vel_y.isel(time=int(it)).values, phi) / s
    return _velocity_dataset(ds, idx, vx, vy)


def voronoi_velocity_field(ds, t_min=None, time_index=None, stride=1, width=None):
    """:func:`velocity_field` without ``phi`` frames: each cell's ``phi_i`` is taken as
    its Voronoi cell (the grid points nearer its centre than any other's, on the
    periodic box), so ``v(x)`` is the velocity of the nearest cell's centre of mass,
    smoothed by a Gaussian of standard deviation ``width`` (default ``pi lam / sqrt(12)``,
    that of the slope of the equilibrium interface ``(1 + tanh(n/lam))/2``, so that a
    straight boundary is crossed over the distance a ``phi`` one is). A confluent
    layer's cells are close to the Voronoi cells of their centres, so this is the
    coarse-grained field at every frame of the per-cell series (``com_x, com_y,
    vel_x, vel_y``), where ``phi`` is kept only every ``output.field_every`` frames;
    ``runs/fig3.py`` compares the two on frames that have ``phi``. ``stride``: every
    ``stride``-th frame after ``t_min``. Same Dataset as :func:`velocity_field`."""
    from scipy.spatial import cKDTree

    idx = series_index(ds, t_min, stride) if time_index is None else np.atleast_1d(time_index)
    L = box_size(ds)
    if width is None:
        width = np.pi * float(read_param(ds.attrs, "model.lam")) / np.sqrt(12.0)
    X, Y = np.meshgrid(ds.x.values, ds.y.values)
    grid_points = _in_box(np.stack([X.ravel(), Y.ravel()], axis=1), L)
    ny, nx = X.shape
    ky = 2 * np.pi * np.fft.fftfreq(ny, d=L[1] / ny)
    kx = 2 * np.pi * np.fft.rfftfreq(nx, d=L[0] / nx)
    blur = np.exp(-0.5 * width ** 2 * (ky[:, None] ** 2 + kx[None, :] ** 2))
    cx, cy = ds.com_x.values[idx], ds.com_y.values[idx]
    vx_c, vy_c = ds.vel_x.values[idx], ds.vel_y.values[idx]
    vx = np.empty((len(idx), ny, nx))
    vy = np.empty_like(vx)
    for k in range(len(idx)):
        tree = cKDTree(_in_box(np.stack([cx[k], cy[k]], axis=1), L), boxsize=L)
        near = tree.query(grid_points)[1].reshape(ny, nx)
        for out, v in ((vx, vx_c[k]), (vy, vy_c[k])):
            out[k] = np.fft.irfft2(np.fft.rfft2(v[near]) * blur, s=(ny, nx))
    return _velocity_dataset(ds, idx, vx, vy, field="voronoi", width=width)


def series_index(ds, t_min=None, stride=1):
    """Indices of every ``stride``-th written frame of the per-cell series at or after
    ``t_min`` (frames whose ``time`` is missing were cut short and are skipped)."""
    t = ds.time.values
    idx = np.nonzero(np.isfinite(t) & (t >= (t_min if t_min is not None else -np.inf)))[0]
    return idx[::max(1, int(stride))]


def _in_box(points, L):
    """``points (n, 2)`` wrapped into ``[0, L)`` (as ``cKDTree(boxsize=L)`` requires)."""
    p = np.mod(points, L)
    return np.where(p >= L, p - np.asarray(L), p)


def _velocity_dataset(ds, idx, vx, vy, **attrs):
    """The Dataset of :func:`velocity_field` (and :func:`pointwise_velocity_field`):
    ``vx, vy (time, y, x)`` at the times ``ds.time[idx]``, ``attrs`` on the Dataset."""
    import xarray as xr

    coords = {"time": ds.time.values[idx], "y": ds.y, "x": ds.x}
    units = {"units": "length/time"}
    return xr.Dataset({"vx": (("time", "y", "x"), vx, dict(units, long_name="velocity x")),
                       "vy": (("time", "y", "x"), vy, dict(units, long_name="velocity y"))},
                      coords=coords, attrs=attrs)


def pointwise_velocity_field(ds, t_min=None, time_index=None, window=None, progress=False):
    """The local formulation's velocity field (``model.velocity = "local"``): eq. 2's
    velocity ``v_i(x)`` of every point of every cell, coarse-grained as in
    :func:`velocity_field`, ``v(x) = sum_i phi_i v_i(x) / sum_i phi_i``, where
    :func:`velocity_field` puts each cell's centre-of-mass velocity in place of
    ``v_i(x)``. Computed again from each stored ``phi`` frame and the polarities at its
    time, with the run's own scene (its ``scene_toml``) on per-cell windows of side
    ``window`` (default the run's; the box when the run had none). Same Dataset as
    :func:`velocity_field`; ``progress``: a bar over the frames."""
    from . import scene as scene_mod
    from .simulation import Simulation

    scene = scene_mod.loads(ds.attrs["scene_toml"],
                            {"cells.relax": 0.0, "numerics.threads": 1,
                             **({} if window is None else {"numerics.window": float(window)})})
    if scene.model.velocity != "local":
        raise ValueError(f"{scene.name!r} ran with model.velocity = "
                         f"{scene.model.velocity!r}: rigid cells move with one velocity each, "
                         "use velocity_field")
    sim = Simulation(scene)
    layer, geo, cg = sim.layer, sim.geometry, sim.cell_grid
    idx = field_times(ds, t_min) if time_index is None else np.atleast_1d(time_index)
    vx = np.empty((len(idx), ds.sizes["y"], ds.sizes["x"]))
    vy = np.empty_like(vx)
    rng = np.random.default_rng(0)     # unused: the state's noise is not drawn here
    frames = idx
    if progress:
        from tqdm import tqdm
        frames = tqdm(idx, desc="pointwise velocity", unit="frame")
    for k, it in enumerate(frames):
        phi = phi_frame(ds, int(it)).values.astype(np.float64)
        theta = ds.theta.isel(time=int(it)).values
        state = sim.state_from_fields(phi, theta, rng)
        ux, uy = layer.pointwise_velocity(state.phih, state.theta, state.origin)
        w = np.clip(cg.irfft2(state.phih), 0.0, None)
        s = geo.scatter(w, state.origin)
        s = np.where(s > 1e-12, s, np.inf)
        vx[k] = geo.scatter(w * ux, state.origin) / s
        vy[k] = geo.scatter(w * uy, state.origin) / s
    return _velocity_dataset(ds, idx, vx, vy, velocity="pointwise (eq. 2)")


def _spectral_derivative(f, L, axis):
    n = f.shape[axis]
    k = 2 * np.pi * np.fft.fftfreq(n, d=L / n)
    if n % 2 == 0:
        k[n // 2] = 0.0   # the Nyquist mode's derivative is undefined for a real field
    shape = [1] * f.ndim
    shape[axis] = n
    return np.real(np.fft.ifft(1j * k.reshape(shape) * np.fft.fft(f, axis=axis), axis=axis))


def vorticity(vfield, L=None):
    """Vorticity ``w = d_x v_y - d_y v_x`` (Fig. 3b) of a :func:`velocity_field`,
    spectral derivatives on the periodic box. A DataArray ``(time, y, x)``."""
    import xarray as xr

    if L is None:
        hx = float(vfield.x[1] - vfield.x[0])
        hy = float(vfield.y[1] - vfield.y[0])
        L = (vfield.sizes["x"] * hx, vfield.sizes["y"] * hy)
    w = (_spectral_derivative(vfield.vy.values, L[0], -1)
         - _spectral_derivative(vfield.vx.values, L[1], -2))
    return xr.DataArray(w, dims=vfield.vx.dims, coords=vfield.vx.coords, name="vorticity",
                        attrs={"long_name": "vorticity d_x v_y - d_y v_x", "units": "1/time"})


def radial_correlation(fields, L, subtract_mean=False, nbins=None):
    """Radially averaged, normalised autocorrelation ``C(r) = <f(x) . f(x + r)> / <|f|^2>``
    of periodic fields, computed with FFTs (Wiener-Khinchin) and averaged over frames.

    ``fields``: ``(frame, component, ny, nx)`` (a scalar field has one component).
    ``L = (Lx, Ly)``. Bins of width one grid spacing up to half the smaller box side.
    Returns ``(r, C)``."""
    return radial_average(autocorrelation_sum(fields, subtract_mean) / len(fields), L, nbins)


def autocorrelation_sum(fields, subtract_mean=False):
    """``sum_frames <f(x) . f(x + dr)>_x`` on the grid of displacements ``dr`` ``(ny,
    nx)``: what :func:`radial_correlation` averages, summed so that frames can be added
    a block at a time."""
    f = np.asarray(fields, dtype=np.float64)
    if f.ndim == 3:
        f = f[:, None]
    if subtract_mean:
        f = f - f.mean(axis=(-2, -1), keepdims=True)
    ny, nx = f.shape[-2:]
    fh = np.fft.rfft2(f)
    corr = np.fft.irfft2((fh * fh.conj()).real, s=(ny, nx)).sum(axis=(0, 1))
    return corr / (nx * ny)


def radial_average(corr, L, nbins=None):
    """``(r, C)``: the autocorrelation ``corr`` over displacements (``(ny, nx)``, as from
    :func:`autocorrelation_sum`) averaged over bins of ``|dr|`` one grid spacing wide,
    up to half the smaller box side, and normalised by its value at 0."""
    ny, nx = corr.shape
    hx, hy = L[0] / nx, L[1] / ny
    dx = np.minimum(np.arange(nx), nx - np.arange(nx)) * hx
    dy = np.minimum(np.arange(ny), ny - np.arange(ny)) * hy
    r = np.hypot(dx[None, :], dy[:, None])
    h = min(hx, hy)
    nbins = nbins or int(0.5 * min(L) / h) + 1
    b = np.rint(r / h).astype(int)
    keep = b < nbins
    num = np.bincount(b[keep], corr[keep], minlength=nbins)
    cnt = np.bincount(b[keep], minlength=nbins)
    c = num / np.where(cnt > 0, cnt, 1)
    c0 = corr[0, 0]
    return np.arange(nbins) * h, (c / c0 if c0 > 0 else np.full(nbins, np.nan))


def correlations(ds, t_min=None, subtract_mean=False, field="phi", stride=1, block=100):
    """Velocity-velocity and vorticity-vorticity correlation functions (Fig. 3c-f),
    radially averaged and averaged over the frames after ``t_min``. A Dataset over
    ``r`` with ``C_vv`` and ``C_ww``; ``subtract_mean`` removes each frame's mean (the
    flock's drift) first. ``field="phi"``: :func:`velocity_field` on the ``phi`` frames;
    ``"voronoi"``: :func:`voronoi_velocity_field` on every ``stride``-th frame of the
    series, ``block`` frames at a time."""
    import xarray as xr

    L = box_size(ds)
    if field == "phi":
        blocks = [velocity_field(ds, t_min)]
    elif field == "voronoi":
        idx = series_index(ds, t_min, stride)
        blocks = (voronoi_velocity_field(ds, time_index=idx[i:i + block])
                  for i in range(0, len(idx), block))
    else:
        raise ValueError(f"field must be 'phi' or 'voronoi', not {field!r}")
    svv = sww = 0.0
    frames = 0
    for v in blocks:
        svv = svv + autocorrelation_sum(np.stack([v.vx.values, v.vy.values], axis=1),
                                        subtract_mean)
        sww = sww + autocorrelation_sum(vorticity(v, L).values, subtract_mean)
        frames += v.sizes["time"]
    if frames == 0:
        raise ValueError(f"no frames at or after t_min = {t_min}")
    r, cvv = radial_average(svv / frames, L)
    _, cww = radial_average(sww / frames, L)
    return xr.Dataset({"C_vv": ("r", cvv, {"long_name": "velocity-velocity correlation"}),
                       "C_ww": ("r", cww, {"long_name": "vorticity-vorticity correlation"})},
                      coords={"r": ("r", r, {"units": "length"})})


def correlation_length(r, c, level=0.0):
    """First ``r`` where ``c`` falls to ``level`` (linear interpolation); NaN if never."""
    r, c = np.asarray(r), np.asarray(c)
    below = np.nonzero(c <= level)[0]
    if below.size == 0 or below[0] == 0:
        return float("nan")
    k = below[0]
    return float(r[k - 1] + (c[k - 1] - level) * (r[k] - r[k - 1]) / (c[k - 1] - c[k]))


# ----------------------------------------------------------------------------------------
# the state and a summary

def state_label(rearrangement_rate, vicsek_, n_cells=PAPER_CELLS, jammed_below=0.15,
                flocking_above=0.15, reference_cells=PAPER_CELLS) -> str:
    """``"flocking"`` when ``V_a`` exceeds the flocking threshold, else ``"jammed"`` when
    the rearrangement rate is below the jamming threshold, else ``"liquid"`` (Fig. 2c,d;
    the paper uses 0.15 for both, for its 233 cells).

    Both observables depend on the number of cells, so a smaller box is compared with
    thresholds carried over from ``reference_cells`` (default the paper's 233):

    - the rate counts cells of the whole layer, so ``rate * reference_cells / n_cells``
      is compared with ``jammed_below``;
    - ``V_a`` of ``N`` random directions is ``sqrt(pi / 4N)`` on average (0.058 for 233
      cells, 0.116 for 58), so ``V_a`` is compared with
      ``flocking_above * sqrt(reference_cells / n_cells)``, the same multiple of that
      random baseline as in the paper.

    ``reference_cells=None`` compares the raw values with the raw thresholds. A single
    cell is ``"unknown"``: jamming and flocking are states of a layer (its ``V_a`` is 1
    and its rearrangement rate 0 by definition)."""
    if n_cells < 2:
        return "unknown"
    scale = 1.0 if reference_cells is None else reference_cells / n_cells
    if np.isfinite(vicsek_) and vicsek_ > flocking_above * np.sqrt(scale):
        return "flocking"
    if not np.isfinite(rearrangement_rate):
        return "unknown"
    return "jammed" if rearrangement_rate * scale < jammed_below else "liquid"


def flock_kind(rearrangement_rate, vicsek_, n_cells=PAPER_CELLS, jammed_below=0.15,
               flocking_above=0.15, reference_cells=PAPER_CELLS) -> str:
    """Which of section 3.4's two flocks a flocking layer is: ``"liquid-like"`` where
    cells rearrange within the flock (the rate at or above the jamming threshold),
    ``"solid-like"`` where they do not; ``""`` for a layer that does not flock. The
    thresholds as in :func:`state_label` (carried over from ``reference_cells``)."""
    if state_label(rearrangement_rate, vicsek_, n_cells, jammed_below, flocking_above,
                   reference_cells) != "flocking" or not np.isfinite(rearrangement_rate):
        return ""
    scale = 1.0 if reference_cells is None else reference_cells / n_cells
    return "liquid-like" if rearrangement_rate * scale >= jammed_below else "solid-like"


def until(ds, t_max=None):
    """``ds`` without the output times after ``t_max`` (all of it for ``None``): every
    observable of the result is read over ``t <= t_max``. The contact record and a thinned
    ``phi`` keep their own dimensions and are read through the kept times, so slicing
    ``time`` is enough."""
    if t_max is None:
        return ds
    if t_max < float(ds.time[0]):
        raise ValueError(f"t_max = {t_max:g} is before the first output time "
                         f"(t = {float(ds.time[0]):g})")
    return ds.sel(time=slice(None, float(t_max)))


def summary(ds_or_path, t_min=None, on=0.3, off=0.15, jammed_below=0.15, flocking_above=0.15,
            reference_cells=PAPER_CELLS, source="auto", stride=1, t_max=None) -> dict:
    """All scalar observables of one run as a dict: ``rearrangement_rate``,
    ``rearrangement_rate_per_cell``, ``deformation``, ``speed``, ``vicsek``, ``state`` and
    the bookkeeping that says what they were computed from, over the output times in
    ``[t_min, t_max]`` (either end open when ``None``: a stretch of a run, to see whether
    its observables are stationary or to compare runs of different lengths). The
    rearrangement rate is NaN when the run stored fewer than two sampling times in
    that stretch. ``source`` and ``stride`` as in :func:`neighbours`."""
    if t_min is not None and t_max is not None and t_max < t_min:
        raise ValueError(f"t_max = {t_max:g} is before t_min = {t_min:g}")
    ds0 = _open(ds_or_path)
    try:
        ds = until(ds0, t_max)
        n = ds.sizes["cell"]
        src = "none"
        try:
            nb = neighbours(ds, t_min, on, off, source, stride)
            src = nb.source
            rate = rearrangement_rate(ds, neighbours_=nb) if nb.time.size >= 2 else float("nan")
            interval = float(np.median(np.diff(nb.time))) if nb.time.size >= 2 else float("nan")
            frames = int(nb.time.size)
        except ValueError:
            rate, interval, frames = float("nan"), float("nan"), 0
        va = vicsek(ds, t_min)
        t = ds.time.values
        t0 = t[0] if t_min is None else max(t[0], t_min)
        out = {
            "rearrangement_rate": rate,
            "rearrangement_rate_per_cell": rate / n,
            "deformation": deformation(ds, t_min),
            "speed": speed(ds, t_min),
            "vicsek": va,
            "state": state_label(rate, va, n, jammed_below, flocking_above, reference_cells),
            "cells": int(n),
            "t_min": float(t0),
            "t_max": float(t[-1]),
            "field_frames": frames,
            "sampling_interval": interval,
            "neighbour_source": src,
        }
    finally:
        if isinstance(ds_or_path, (str, Path)):
            ds0.close()
    return out


# ----------------------------------------------------------------------------------------
# xarray accessor: ds.cells.<observable>(...)

def _register_accessor():
    import xarray as xr

    @xr.register_dataset_accessor("cells")
    class CellsAccessor:
        """The observables of :mod:`spectralcells.analysis` on a run's dataset."""

        def __init__(self, ds):
            self._ds = ds

        def __getattr__(self, name):
            fn = _ACCESSOR_FUNCS.get(name)
            if fn is None:
                raise AttributeError(f"ds.cells has no {name!r}; available: "
                                     f"{', '.join(sorted(_ACCESSOR_FUNCS))}")
            return lambda *a, **k: fn(self._ds, *a, **k)

        def __dir__(self):
            return sorted(_ACCESSOR_FUNCS)


_ACCESSOR_FUNCS = {f.__name__: f for f in (
    deformation, speed, vicsek, vicsek_series, trajectories, mean_square_displacement,
    neighbours, rearrangement_rate, velocity_field, pointwise_velocity_field,
    voronoi_velocity_field, correlations, summary, field_times)}

try:
    _register_accessor()
except ImportError:   # xarray is a base dependency; this only guards odd installs
    pass


# ----------------------------------------------------------------------------------------
# command line: spectralcells analyze OUT.nc

def _cmd(args):
    from .datasets import finite, open_output, read_errors
    from .scene import SceneError

    for opt in ("t_min", "t_max", "on", "off", "jammed_below", "flocking_above"):
        finite(getattr(args, opt), "--" + opt.replace("_", "-"))
    if not 0 <= args.off <= args.on:
        raise SceneError(f"--off {args.off:g} and --on {args.on:g} must satisfy "
                         "0 <= off <= on (contact measures)")
    ds = open_output(args.dataset)
    with ds, read_errors(args.dataset):
        last = float(ds.time[-1])
        if args.t_min is not None and args.t_min > last:
            raise SceneError(f"--t-min {args.t_min:g} is after the last frame of "
                             f"{str(args.dataset)!r} (t = {last:g})")
        if args.t_max is not None and args.t_min is not None and args.t_max < args.t_min:
            raise SceneError(f"--t-max {args.t_max:g} is before --t-min {args.t_min:g}")
        if args.t_max is not None and args.t_max < float(ds.time[0]):
            raise SceneError(f"--t-max {args.t_max:g} is before the first frame of "
                             f"{str(args.dataset)!r} (t = {float(ds.time[0]):g})")
        try:
            res = summary(ds, t_min=args.t_min, on=args.on, off=args.off,
                          jammed_below=args.jammed_below, flocking_above=args.flocking_above,
                          source=args.neighbours, stride=args.stride, t_max=args.t_max)
        except ValueError as exc:   # the data cannot give an observable (too few frames)
            raise SceneError(f"cannot analyze {str(args.dataset)!r}: {exc}") from None
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    labels = {
        "rearrangement_rate": "rearrangement rate (cells/time)",
        "rearrangement_rate_per_cell": "  per cell",
        "deformation": "deformation D",
        "speed": "speed V",
        "vicsek": "Vicsek order V_a",
        "state": "state",
        "cells": "cells",
        "t_min": "sampled from t",
        "t_max": "to t",
        "field_frames": "sampling times used",
        "sampling_interval": "sampling interval",
        "neighbour_source": "neighbours from",
    }
    w = max(len(v) for v in labels.values())
    for key, label in labels.items():
        val = res[key]
        txt = f"{val:.4g}" if isinstance(val, float) else str(val)
        print(f"{label:<{w}}  {txt}")
    return 0


def add_parser(sub):
    p = sub.add_parser("analyze", help="observables of a run (rearrangements, D, V, Vicsek)",
                       description="Print the paper's observables of a run.")
    p.add_argument("dataset", help="netCDF file written by spectralcells run")
    p.add_argument("--t-min", type=float, default=None,
                   help="drop frames before this time (the transient)")
    p.add_argument("--t-max", type=float, default=None,
                   help="drop frames after this time (a stretch of the run)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--on", type=float, default=0.3,
                   help="contact measure above which two cells become neighbours (default 0.3)")
    p.add_argument("--off", type=float, default=0.15,
                   help="contact measure below which neighbours separate (default 0.15)")
    p.add_argument("--neighbours", choices=("auto", "record", "phi"), default="auto",
                   help="neighbours from the run's contact record or from its phi frames "
                        "(default: the record when there is one)")
    p.add_argument("--stride", type=int, default=1,
                   help="use every k-th sampling time for the rearrangement rate")
    p.add_argument("--jammed-below", type=float, default=0.15,
                   help="rearrangement rate (scaled to 233 cells) below which a run is jammed")
    p.add_argument("--flocking-above", type=float, default=0.15,
                   help="Vicsek order parameter above which a run is flocking")
    p.set_defaults(func=_cmd)
