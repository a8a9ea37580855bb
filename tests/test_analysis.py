"""Observables on synthetic datasets with known answers."""
import json

import numpy as np
import pytest
import xarray as xr
from scipy.special import j0

from spectralcells import analysis as an
from spectralcells.grid import Grid
from spectralcells.physics import deformation_tensor, minimum_image

LAM = 1.5


def dataset(times, n, L=(32.0, 32.0), phi=None, **series):
    """A dataset shaped like spectralcells run output; missing series are zeros."""
    times = np.asarray(times, float)
    ny, nx = (phi.shape[-2:] if phi is not None else (int(L[1]), int(L[0])))
    coords = {"time": times, "cell": np.arange(n), "x": np.arange(nx) * L[0] / nx,
              "y": np.arange(ny) * L[1] / ny}
    data = {}
    for name in ("com_x", "com_y", "vel_x", "vel_y", "theta", "area", "D_xx", "D_xy"):
        v = series.get(name, np.zeros((times.size, n)))
        data[name] = (("time", "cell"), np.broadcast_to(v, (times.size, n)).astype(float))
    if phi is not None:
        data["phi"] = (("time", "cell", "y", "x"), phi.astype(np.float32))
    return xr.Dataset(data, coords=coords, attrs={"domain.size": np.array(L), "model.lam": LAM})


def partition(centres, L, shape):
    """Smooth Voronoi cells: ``phi_i = exp(-b d_i^2) / sum_j exp(-b d_j^2)`` (a partition
    of unity whose interfaces are tanh profiles of width about ``lam`` at the bisectors)."""
    ny, nx = shape
    x = np.arange(nx) * L[0] / nx
    y = np.arange(ny) * L[1] / ny
    d2 = np.stack([minimum_image(x[None, :] - cx, L[0]) ** 2
                   + minimum_image(y[:, None] - cy, L[1]) ** 2 for cx, cy in centres])
    a = np.min([np.hypot(*minimum_image(np.subtract(p, q), np.asarray(L)))
                for i, p in enumerate(centres) for q in centres[i + 1:]])
    b = 1.0 / (LAM * a)
    e = -b * (d2 - d2.min(axis=0))
    w = np.exp(e)
    return w / w.sum(axis=0)


# ---------------------------------------------------------------------------------------
# speed, Vicsek, deformation from the series

def test_vicsek_is_one_when_all_cells_move_one_way(rng):
    n, t = 40, 7
    s = rng.uniform(0.01, 0.1, (t, n))
    ds = dataset(np.arange(t), n, vel_x=s * np.cos(0.7), vel_y=s * np.sin(0.7))
    assert an.vicsek(ds) == pytest.approx(1.0, abs=1e-12)
    assert an.speed(ds) == pytest.approx(s.mean(), rel=1e-12)


def test_vicsek_of_random_directions_is_the_random_baseline(rng):
    n, t = 233, 400
    a = rng.uniform(-np.pi, np.pi, (t, n))
    ds = dataset(np.arange(t), n, vel_x=np.cos(a), vel_y=np.sin(a))
    assert an.vicsek(ds) == pytest.approx(np.sqrt(np.pi / (4 * n)), rel=0.05)


def test_t_min_drops_the_transient():
    n = 5
    v = np.concatenate([np.full((3, n), 10.0), np.full((4, n), 1.0)])
    ds = dataset(np.arange(7.0), n, vel_x=v)
    assert an.speed(ds) > 4
    assert an.speed(ds, t_min=3) == pytest.approx(1.0)


def test_deformation_is_mean_norm_of_the_tensor():
    dxx = np.array([[3.0, 0.0], [0.0, 1.0]])
    dxy = np.array([[4.0, 1.0], [2.0, 0.0]])
    ds = dataset([0.0, 1.0], 2, D_xx=dxx, D_xy=dxy)
    assert an.deformation(ds) == pytest.approx((5 + 1 + 2 + 1) / 4)


def ellipse_phi(grid, a, b, psi, centre):
    """``(1 - tanh(d/lam))/2`` with ``d`` the signed distance to an ellipse of semi-axes
    ``a`` (along angle ``psi``) and ``b``; also the ellipse's outward normals and arc
    elements for the sharp-interface quadrature."""
    s = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    c, sn = np.cos(psi), np.sin(psi)
    ex, ey = a * np.cos(s), b * np.sin(s)
    px, py = centre[0] + c * ex - sn * ey, centre[1] + sn * ex + c * ey
    X, Y = grid.meshgrid()
    d2 = (X.ravel()[:, None] - px) ** 2 + (Y.ravel()[:, None] - py) ** 2
    dist = np.sqrt(d2.min(axis=1)).reshape(X.shape)
    u, v = X - centre[0], Y - centre[1]
    inside = ((c * u + sn * v) / a) ** 2 + ((-sn * u + c * v) / b) ** 2 < 1
    d = np.where(inside, -dist, dist)
    phi = 0.5 * (1 - np.tanh(d / LAM))
    # tangent (dx/ds, dy/ds) -> normal; ds = |tangent| ds
    tx, ty = c * (-a * np.sin(s)) - sn * (b * np.cos(s)), sn * (-a * np.sin(s)) + c * (b * np.cos(s))
    norm = np.hypot(tx, ty)
    nx, ny = ty / norm, -tx / norm
    ds_ = norm * (2 * np.pi / s.size)
    return phi, nx, ny, ds_


@pytest.mark.parametrize("psi", [0.0, 0.4, 1.2])
def test_deformation_tensor_of_an_ellipse(psi):
    """Across a tanh interface ``int |grad phi|^2 dn = 1/(3 lam)``, so for a smooth
    outline ``D_xx = -(1/(6 lam)) oint (n_x^2 - n_y^2) ds``, ``D_xy = -(1/(3 lam)) oint
    n_x n_y ds``; the long axis is along ``psi``: ``(D_xx, D_xy) = D (cos 2psi, sin 2psi)``."""
    grid = Grid((64.0, 64.0), 0.5, planner="estimate", wisdom=False)
    phi, nx, ny, dl = ellipse_phi(grid, 9.0, 5.0, psi, (31.0, 33.0))
    Dxx, Dxy = deformation_tensor(grid.rfft2(phi[None]), grid)
    exx = -np.sum((nx * nx - ny * ny) * dl) / (6 * LAM)
    exy = -np.sum(nx * ny * dl) / (3 * LAM)
    D = np.hypot(exx, exy)
    assert D > 0.5   # elongated: a real test
    assert float(Dxx[0]) == pytest.approx(exx, abs=0.02 * D)
    assert float(Dxy[0]) == pytest.approx(exy, abs=0.02 * D)
    assert np.arctan2(float(Dxy[0]), float(Dxx[0])) / 2 == pytest.approx(
        (psi + np.pi / 2) % np.pi - np.pi / 2, abs=0.01)
    # and the dataset observable is its norm
    ds = dataset([0.0], 1, D_xx=Dxx[None], D_xy=Dxy[None])
    assert an.deformation(ds) == pytest.approx(D, rel=0.02)


def test_disc_is_undeformed():
    grid = Grid((48.0, 48.0), 1.0, planner="estimate", wisdom=False)
    phi, *_ = ellipse_phi(grid, 6.0, 6.0, 0.0, (20.0, 25.0))
    Dxx, Dxy = deformation_tensor(grid.rfft2(phi[None]), grid)
    assert abs(float(Dxx[0])) < 0.02 and abs(float(Dxy[0])) < 0.02


# ---------------------------------------------------------------------------------------
# neighbours and rearrangements

def hex_centres(nx_, ny_, a):
    pts = [((i + 0.5 * (j % 2)) * a, j * a * np.sqrt(3) / 2) for j in range(ny_) for i in range(nx_)]
    return np.array(pts) + 0.3, (nx_ * a, ny_ * a * np.sqrt(3) / 2)


def test_fixed_hexagonal_tiling_has_six_neighbours_and_no_rearrangements(rng):
    centres, L = hex_centres(6, 6, 7.6)
    shape = (int(round(L[1])), int(round(L[0])))
    frames = np.stack([partition(centres + rng.normal(0, 0.3, centres.shape), L, shape)
                       for _ in range(6)])
    ds = dataset(np.arange(6) * 5.0, len(centres), L=L, phi=frames)
    nb = an.neighbours(ds)
    assert np.all(nb.counts() == 6)
    assert an.rearrangement_rate(ds) == 0.0


def row(order, a, L):
    centres = np.array([(a * (k + 0.5), 0.5 * L[1]) for k in range(len(order))])
    out = np.empty_like(centres)
    out[np.asarray(order)] = centres   # cell order[k] sits at slot k
    return out


def test_swapping_two_cells_in_a_ring_changes_four_neighbour_sets():
    """Six strips in a periodic row; swapping cells 2 and 3 changes the neighbours of
    cells 1, 2, 3, 4 (1 and 4 trade 2 for 3 and back), not those of 0 and 5."""
    a, L = 8.0, (48.0, 16.0)
    shape = (16, 48)
    before = partition(row([0, 1, 2, 3, 4, 5], a, L), L, shape)
    after = partition(row([0, 1, 3, 2, 4, 5], a, L), L, shape)
    frames = np.stack([before, before, after, after])
    ds = dataset([0.0, 2.0, 4.0, 6.0], 6, L=L, phi=frames)
    nb = an.neighbours(ds)
    assert np.all(nb.counts() == 2)
    changed = nb.changed()
    assert changed.sum() == 4
    np.testing.assert_array_equal(np.nonzero(changed[1])[0], [1, 2, 3, 4])
    assert an.rearrangement_rate(ds) == pytest.approx(4 / 6.0)
    assert an.rearrangement_rate(ds, t_min=4.0) == 0.0   # after the swap, nothing changes


def test_hysteresis_keeps_a_contact_between_the_thresholds():
    a, L = 8.0, (48.0, 16.0)
    base = partition(row(range(6), a, L), L, (16, 48))
    c = an.contact_lengths(base[:2], 1.0, LAM)[0, 1]
    assert c > 1.0   # strips touch along the full height
    weak = base.copy()
    weak[1] *= np.sqrt(0.5 * 0.3 / c) ** 0.5   # contact of cells 0, 1 drops into (off, on)
    frames = np.stack([base, weak, base])
    ds = dataset([0.0, 1.0, 2.0], 6, L=L, phi=frames)
    c_weak = an.contact_lengths(weak[:2], 1.0, LAM)[0, 1]
    on, off = 2.0 * c_weak, 0.5 * c_weak
    assert an.rearrangement_rate(ds, on=on, off=off) == 0.0
    assert an.rearrangement_rate(ds, on=on, off=on) > 0.0     # a single threshold flickers


# ---------------------------------------------------------------------------------------
# fields and correlations

def test_correlation_of_a_plane_wave_is_bessel_j0():
    """The radial average of ``cos(k . dr)`` over directions is ``J0(k r)``."""
    L, n = 64.0, 128
    x = np.arange(n) * L / n
    k = 2 * np.pi * 3 / L
    f = np.cos(k * x)[None, :] * np.ones((n, 1))
    r, c = an.radial_correlation(f[None], (L, L))
    sel = (r > 2) & (r < 25)
    assert np.max(np.abs(c[sel] - j0(k * r[sel]))) < 0.04
    assert c[0] == pytest.approx(1.0)
    assert an.correlation_length(r, c) == pytest.approx(2.405 / k, rel=0.05)


def test_uniform_velocity_field_and_zero_vorticity():
    a, L = 8.0, (48.0, 16.0)
    phi = partition(row(range(6), a, L), L, (16, 48))[None]
    ds = dataset([0.0], 6, L=L, phi=phi, vel_x=np.full((1, 6), 0.2), vel_y=np.full((1, 6), -0.1))
    v = an.velocity_field(ds)
    np.testing.assert_allclose(v.vx.values, 0.2, rtol=1e-6)
    np.testing.assert_allclose(v.vy.values, -0.1, rtol=1e-6)
    assert np.max(np.abs(an.vorticity(v).values)) < 1e-6
    cor = an.correlations(ds)
    np.testing.assert_allclose(cor.C_vv.values, 1.0, rtol=1e-6)


def test_shear_of_strips_gives_the_vorticity_of_the_profile():
    """Strips moving along y with ``v_y = U sin(k x_i)``: the vorticity ``d_x v_y`` follows
    ``U k cos(k x)``."""
    a, L = 4.0, (48.0, 16.0)
    centres = row(range(12), a, L)
    phi = partition(centres, L, (16, 48))[None]
    k = 2 * np.pi / L[0]
    vy = 0.1 * np.sin(k * centres[:, 0])
    ds = dataset([0.0], 12, L=L, phi=phi, vel_y=vy[None])
    w = an.vorticity(an.velocity_field(ds)).values[0].mean(axis=0)
    expect = 0.1 * k * np.cos(k * ds.x.values)
    assert np.corrcoef(w, expect)[0, 1] > 0.9   # piecewise-constant strips
    assert np.mean(w * expect) / np.mean(expect * expect) == pytest.approx(1.0, abs=0.15)


def jittered_layer(rng, m=6, a=8.0, frames=3):
    """``m x m`` cells on a jittered square lattice of spacing ``a`` in a periodic box,
    random velocities per frame: the series and the smooth Voronoi ``phi`` of each
    frame."""
    L = (m * a, m * a)
    base = np.array([(a * (i + 0.5), a * (j + 0.5)) for j in range(m) for i in range(m)])
    cx, cy, phis = [], [], []
    for _ in range(frames):
        c = (base + rng.uniform(-0.2 * a, 0.2 * a, base.shape)) % L[0]
        cx.append(c[:, 0])
        cy.append(c[:, 1])
        phis.append(partition(c, L, (int(L[1]), int(L[0]))))
    n = m * m
    vx, vy = rng.normal(size=(frames, n)), rng.normal(size=(frames, n))
    return dataset(np.arange(frames, dtype=float), n, L=L, phi=np.stack(phis),
                   com_x=np.array(cx), com_y=np.array(cy), vel_x=vx, vel_y=vy)


def test_voronoi_field_takes_the_nearest_centre_across_the_periodic_edge():
    """Unsmoothed, each point has the velocity of the nearest centre by the periodic
    distance: x = 31 is 2 from the centre at x = 1 and 15 from the one at x = 16."""
    L = (32.0, 32.0)
    ds = dataset([0.0], 2, L=L, com_x=np.array([[1.0, 16.0]]), com_y=np.array([[16.0, 16.0]]),
                 vel_x=np.array([[1.0, -1.0]]))
    v = an.voronoi_velocity_field(ds, width=1e-9).vx.values[0]
    assert v[16, 31] == pytest.approx(1.0)
    assert v[16, 14] == pytest.approx(-1.0)
    assert v[16, 8] == pytest.approx(1.0)
    assert v[16, 9] == pytest.approx(-1.0)      # 8 from x = 1, 7 from x = 16
    assert np.all(np.abs(v) <= 1.0 + 1e-12)


def test_voronoi_field_of_uniform_motion_is_uniform():
    ds = dataset([0.0, 1.0], 3, com_x=np.array([[3.0, 12.0, 25.0]]),
                 com_y=np.array([[5.0, 20.0, 9.0]]), vel_x=np.full((2, 3), 0.3),
                 vel_y=np.full((2, 3), -0.2))
    v = an.voronoi_velocity_field(ds)
    np.testing.assert_allclose(v.vx.values, 0.3, atol=1e-12)
    np.testing.assert_allclose(v.vy.values, -0.2, atol=1e-12)
    np.testing.assert_allclose(an.correlations(ds, field="voronoi").C_vv.values, 1.0, atol=1e-12)


def test_voronoi_field_matches_the_phi_field_of_a_confluent_layer(rng):
    """On smooth Voronoi cells of width lam the two coarse-grained fields agree point by
    point and in their correlation lengths."""
    ds = jittered_layer(rng)
    a, b = an.velocity_field(ds), an.voronoi_velocity_field(ds)
    for c in ("vx", "vy"):
        assert np.corrcoef(a[c].values.ravel(), b[c].values.ravel())[0, 1] > 0.97
    ca, cb = an.correlations(ds), an.correlations(ds, field="voronoi")
    for c in ("C_vv", "C_ww"):
        la = an.correlation_length(ca.r.values, ca[c].values)
        lb = an.correlation_length(cb.r.values, cb[c].values)
        assert lb == pytest.approx(la, rel=0.1)


def test_correlations_in_blocks_equal_all_frames_at_once(rng):
    ds = jittered_layer(rng, frames=5)
    one = an.correlations(ds, field="voronoi", block=100, subtract_mean=True)
    many = an.correlations(ds, field="voronoi", block=2, subtract_mean=True)
    np.testing.assert_allclose(many.C_vv.values, one.C_vv.values, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(many.C_ww.values, one.C_ww.values, rtol=1e-12, atol=1e-14)
    v = an.voronoi_velocity_field(ds)
    r, c = an.radial_correlation(np.stack([v.vx.values, v.vy.values], 1), an.box_size(ds), True)
    np.testing.assert_allclose(one.C_vv.values, c, rtol=1e-12, atol=1e-14)
    via = ds.cells.correlations(field="voronoi", subtract_mean=True)   # the accessor
    np.testing.assert_array_equal(via.C_vv.values, one.C_vv.values)
    with pytest.raises(ValueError, match="no frames"):
        an.correlations(ds, t_min=100.0, field="voronoi")
    with pytest.raises(ValueError, match="'phi' or 'voronoi'"):
        an.correlations(ds, field="pointwise")


def test_trajectories_unwrap_the_periodic_box():
    t = np.arange(50.0)
    L = 32.0
    x = (3.0 + 1.7 * t) % L            # crosses the boundary several times
    y = (30.0 - 0.9 * t) % L
    ds = dataset(t, 1, L=(L, L), com_x=x[:, None], com_y=y[:, None])
    tr = an.trajectories(ds)
    np.testing.assert_allclose(tr.x.values[:, 0], 3.0 + 1.7 * t)
    np.testing.assert_allclose(tr.y.values[:, 0], 30.0 - 0.9 * t)
    msd = an.mean_square_displacement(ds)
    assert float(msd[-1]) == pytest.approx((1.7 ** 2 + 0.9 ** 2) * 49 ** 2)


# ---------------------------------------------------------------------------------------
# state label, summary, accessor, CLI

def test_state_label_thresholds():
    assert an.state_label(0.1, 0.05) == "jammed"
    assert an.state_label(0.2, 0.05) == "liquid"
    assert an.state_label(0.2, 0.2) == "flocking"
    assert an.state_label(0.2, 0.2, flocking_above=0.3) == "liquid"
    # a quarter of the paper's cells: the rate scales with N, V_a's baseline with 1/sqrt(N)
    assert an.state_label(0.05, 0.05, n_cells=58) == "liquid"
    assert an.state_label(0.05, 0.05, n_cells=58, reference_cells=None) == "jammed"
    assert an.state_label(0.02, 0.25, n_cells=58) == "jammed"


def test_flock_kind_is_the_rate_within_a_flock():
    """Section 3.4's two flocks: liquid-like where cells rearrange within it, solid-like
    where they do not; a layer that does not flock is neither, whatever its rate."""
    assert an.flock_kind(0.2, 0.9) == "liquid-like"
    assert an.flock_kind(0.1, 0.9) == "solid-like"
    assert an.flock_kind(0.15, 0.9) == "liquid-like"           # the threshold itself
    assert an.flock_kind(5.0, 0.1) == an.flock_kind(0.0, 0.1) == ""
    assert an.flock_kind(float("nan"), 0.9) == ""               # no rate: no kind
    # 800 cells: a rate of 0.4 is 0.117 per 233 cells, below the threshold
    assert an.flock_kind(0.4, 0.9, n_cells=800) == "solid-like"
    assert an.flock_kind(0.4, 0.9, n_cells=800, reference_cells=None) == "liquid-like"


def test_summary_accessor_and_cli(tmp_path, capsys):
    from spectralcells.cli import main

    a, L = 8.0, (48.0, 16.0)
    before = partition(row([0, 1, 2, 3, 4, 5], a, L), L, (16, 48))
    after = partition(row([0, 1, 3, 2, 4, 5], a, L), L, (16, 48))
    ds = dataset([0.0, 2.0, 4.0], 6, L=L, phi=np.stack([before, before, after]),
                 vel_x=np.full((3, 6), 0.1))
    s = ds.cells.summary()
    assert s["rearrangement_rate"] == pytest.approx(1.0)
    assert s["vicsek"] == pytest.approx(1.0) and s["state"] == "flocking"
    assert ds.cells.speed() == pytest.approx(0.1)
    path = tmp_path / "run.nc"
    ds.to_netcdf(path)
    assert main(["analyze", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("rearrangement_rate", "deformation", "speed", "vicsek", "state"):
        assert key in out
    assert out["rearrangement_rate"] == pytest.approx(1.0)
    assert main(["analyze", str(path), "--t-min", "2"]) == 0
    assert "Vicsek" in capsys.readouterr().out


def test_a_stretch_of_a_run_is_read_between_t_min_and_t_max(tmp_path, capsys):
    """The swap of cells 2 and 3 happens between t = 2 and 4: read up to t = 2 the
    layer has not rearranged, up to 4 it has (4 cells in 4 time units), and the speed
    is that of the frames kept; the stretch's two counts add up to the whole run's."""
    from spectralcells.cli import main

    a, L = 8.0, (48.0, 16.0)
    before = partition(row([0, 1, 2, 3, 4, 5], a, L), L, (16, 48))
    after = partition(row([0, 1, 3, 2, 4, 5], a, L), L, (16, 48))
    speeds = np.array([1.0, 1.0, 3.0, 5.0])[:, None] * np.ones((1, 6))
    ds = dataset([0.0, 2.0, 4.0, 6.0], 6, L=L, phi=np.stack([before, before, after, after]),
                 vel_x=speeds)
    early, late = an.summary(ds, t_max=2.0), an.summary(ds, t_max=4.0)
    assert early["rearrangement_rate"] == 0.0 and early["t_max"] == 2.0
    assert early["speed"] == pytest.approx(1.0)
    assert late["rearrangement_rate"] == pytest.approx(1.0)
    assert late["speed"] == pytest.approx(5.0 / 3.0)
    rest = an.summary(ds, t_min=4.0)
    whole = an.summary(ds)
    assert late["rearrangement_rate"] * 4 + rest["rearrangement_rate"] * 2 == \
        pytest.approx(whole["rearrangement_rate"] * 6)
    with pytest.raises(ValueError, match="before t_min"):
        an.summary(ds, t_min=4.0, t_max=2.0)
    with pytest.raises(ValueError, match="first output time"):
        an.until(ds, -1.0)
    path = tmp_path / "run.nc"
    ds.to_netcdf(path)
    assert main(["analyze", str(path), "--t-max", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rearrangement_rate"] == 0.0
    for bad, why in ((["--t-min", "4", "--t-max", "2"], "before --t-min"),
                     (["--t-max", "-1"], "before the first frame"),
                     (["--t-max", "nan"], "finite")):
        assert main(["analyze", str(path), *bad]) != 0
        assert why in capsys.readouterr().err


def test_pictures_of_a_run(tmp_path):
    from spectralcells import plotting

    a, L = 8.0, (48.0, 16.0)
    frames = np.stack([partition(row(range(6), a, L) + [0.5 * k, 0.0], L, (16, 48))
                       for k in range(3)])
    com = row(range(6), a, L)[:, 0][None] + 0.5 * np.arange(3)[:, None]
    ds = dataset([0.0, 1.0, 2.0], 6, L=L, phi=frames, com_x=com, com_y=np.full((3, 6), 8.0),
                 vel_x=np.full((3, 6), 0.5))
    for fn, name in ((plotting.snapshot, "snap.png"), (plotting.fields_figure, "fields.png"),
                     (plotting.trajectories_figure, "traj.png")):
        assert fn(ds, tmp_path / name).stat().st_size > 1000
    out = plotting.movie(ds, tmp_path / "run.gif", fps=2)
    assert out.suffix == ".gif" and out.stat().st_size > 1000
    assert plotting.correlations_figure({"a": ds}, tmp_path / "c.png").exists()


def test_pointwise_velocity_field_of_a_run_is_eq2s_velocity(tmp_path):
    """The local formulation's velocity field, from a run's stored frames: at a lone
    polar cell's centre (a grid point, where grad phi = 0 by symmetry) it is
    ``alpha phi p / xi``, the polar force density over the friction (the cell's own
    ``phi`` divides out of the coarse-graining); a rigid-cell run is refused."""
    from conftest import local_cells_scene
    from spectralcells.runner import run_scene

    lone = {"model.zeta": 0.0}
    out = tmp_path / "lone.nc"
    run_scene(local_cells_scene(1, **lone), out, progress=False, png=False)
    with xr.open_dataset(out) as ds:
        v = ds.cells.pointwise_velocity_field(time_index=[0])
        theta = float(ds.theta.isel(time=0, cell=0))
        phi_c = float(ds.phi.isel(cell=0).isel({ds.phi.dims[0]: 0})[16, 16])
    assert v.vx.shape == (1, 32, 32)
    # phi is stored in single precision: its round-off enters the gradient at the centre
    expect = 0.05 / 2.0 * np.array([np.cos(theta), np.sin(theta)])
    got = np.array([float(v.vx[0, 16, 16]), float(v.vy[0, 16, 16])])
    assert got == pytest.approx(expect * phi_c, rel=1e-5)
    from spectralcells import plotting
    both = plotting.fields_figure(out, tmp_path / "both.png", fields=("com", "pointwise"))
    assert both.stat().st_size > 1000
    rigid = tmp_path / "rigid.nc"
    run_scene(local_cells_scene(1, **lone, **{"model.velocity": "cell"}), rigid,
              progress=False, png=False)
    with xr.open_dataset(rigid) as ds, pytest.raises(ValueError, match="velocity_field"):
        an.pointwise_velocity_field(ds)


def test_fd_deformation_study_measures_d_as_the_solver_does():
    """runs/fd_deformation.py's per-frame D: spectrally the solver's own deformation
    tensor (Parseval, eq. 9) on the same field; by central differences the same to
    second order in h (the error falls by about four when h halves)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "runs"))
    import fd_deformation as fdd

    from spectralcells import physics
    from spectralcells.grid import Grid

    def ellipses(n):
        h = 24.0 / n
        x = np.arange(n) * h
        X, Y = np.meshgrid(x, x)
        a = [(12.0, 11.0, 5.0, 3.0, 0.4), (6.0, 17.0, 3.5, 2.5, -1.0)]
        phi = [0.5 * (1 + np.tanh((1 - np.sqrt((((X - cx) * np.cos(t) + (Y - cy) *
                                                   np.sin(t)) / rx) ** 2 +
                                                 ((-(X - cx) * np.sin(t) + (Y - cy) *
                                                   np.cos(t)) / ry) ** 2)) * 3.0))
               for cx, cy, rx, ry, t in a]
        return np.array(phi)

    g = Grid((24.0, 24.0), 0.5, planner="estimate", wisdom=False)
    phi = ellipses(48)
    Dxx, Dxy = physics.deformation_tensor(g.rfft2(phi), g)
    spectral = fdd.deformation_per_frame([phi], 24.0, "spectral")[0]
    # (1e-8 apart: the real-space gradient keeps half of the Nyquist mode Parseval drops)
    assert spectral == pytest.approx(float(np.mean(np.hypot(Dxx, Dxy))), rel=1e-6)
    errs = [abs(fdd.deformation_per_frame([ellipses(n)], 24.0, "central")[0] - spectral)
            for n in (48, 96)]
    assert errs[1] < errs[0] / 3.0
