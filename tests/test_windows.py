"""Per-cell windows (numerics.window): the same equations as the whole-box solver, each
cell on a small periodic grid that follows it."""
import numpy as np
import pytest
import xarray as xr

from conftest import assert_close, make_scene, run_from
from spectralcells import checkpoint as ck, physics
from spectralcells.grid import Grid
from spectralcells.initial import disc_fields
from spectralcells.model import CellLayer
from spectralcells.runner import run_scene
from spectralcells.scene import Model, SceneError, to_toml as scene_toml
from spectralcells.simulation import Simulation, initial_state
from spectralcells.windows import WindowLayer, Windows, adhesion_stabiliser, window_grid

CENTRES = [(10.0, 12.0), (15.5, 11.0), (12.5, 16.0), (25.0, 6.0), (3.0, 22.0)]
RADII = [4.0, 3.5, 4.5, 3.0, 4.0]
MODEL = Model(alpha=0.05, zeta=0.03, omega=0.005)
LOCAL = Model(alpha=0.05, zeta=0.03, omega=0.005, velocity="local")


def close(a, b, rtol=1e-11):
    """Round-off agreement; windows reorder sums, hence 1e-11 by default."""
    assert_close(a, b, rtol)


def _box_and_windows(L, W, kernels, rng, advect="none", model=MODEL, stabiliser=None,
                     h=1.0):
    grid = Grid((L, L), h, planner="estimate", wisdom=False)
    cg = window_grid(grid, W)
    phi = (disc_fields(grid, CENTRES, RADII, 1.5)
           + 0.005 * rng.standard_normal((5,) + grid.shape))
    phih = grid.drop_nyquist(grid.rfft2(phi))
    phi = grid.irfft2(phih)
    box = CellLayer(model, grid, 5, 4.0, adhesion="explicit", kernels=kernels, advect=advect,
                    coupling="implicit", dt=0.5)
    win = WindowLayer(model, grid, cg, 5, 4.0, kernels=kernels, coupling="implicit", dt=0.5,
                      advect=advect, stabiliser=stabiliser)
    return grid, cg, phi, box, win


@pytest.mark.parametrize("kernels,advect,model,h", [
    ("numpy", "none", MODEL, 1.0), ("numba", "none", MODEL, 1.0),
    ("numba", "explicit", MODEL, 1.0), ("numpy", "explicit", LOCAL, 1.0),
    ("numba", "explicit", LOCAL, 1.0), ("numba", "explicit", LOCAL, 0.5)])
def test_box_sized_windows_reproduce_the_box_solver(kernels, advect, model, h, rng):
    """With W = L every window is the box rolled to its cell: rates, areas, shapes and
    velocities equal the box solver's (explicit adhesion, stabiliser off) to round-off,
    with the advection term in the rate too (``advect = "explicit"``), in the
    pointwise formulation (``velocity = "local"``: centre-of-mass velocities), and on a
    grid of half the spacing, where a window's origin in points is twice its offset in
    length (the local formulation's zeta = 0.06 sweeps run so)."""
    if kernels == "numba":
        pytest.importorskip("numba")
    grid, cg, phi, box, win = _box_and_windows(30, 30.0, kernels, rng, advect, model,
                                               stabiliser=0.0, h=h)
    assert cg.shape == grid.shape
    assert np.array_equal(win.lin_diag, box.lin_diag) and win.stab == 0.0
    theta = rng.uniform(-np.pi, np.pi, 5)
    v_prev = 0.01 * rng.standard_normal((2, 5))
    ref = box.explicit(grid.rfft2(phi), theta, v_prev)
    cx, cy = physics.centre_of_mass(grid.rfft2(phi), grid)
    W = win.windows
    origin = W.origins_for(cx, cy)
    assert np.any(origin != 0)
    phih_w = cg.rfft2(W.cut(phi, origin))
    got = win.explicit(phih_w, theta, v_prev, origin)
    close(W.to_grid(cg.irfft2(got.Nh), origin), grid.irfft2(ref.Nh))
    keys = ("vx", "vy") if model.velocity == "cell" else ("vcx", "vcy")
    for key in ("area", "Dxx", "Dxy") + keys:
        close(getattr(got, key), getattr(ref, key))
    close(W.centres(phih_w, origin), (cx, cy))


@pytest.mark.parametrize("model", [MODEL, LOCAL])
def test_fused_window_layer_equals_numpy_reference(model, rng):
    pytest.importorskip("numba")
    grid = Grid((40.0, 36.0), 1.0, planner="estimate", wisdom=False)
    cg = window_grid(grid, 20.0)
    W = Windows(grid, cg)
    centres = np.array(CENTRES) + (1.0, 0.0)
    phi_w, origin = W.discs(centres, RADII, 1.5)
    phih = cg.drop_nyquist(cg.rfft2(phi_w + 0.005 * rng.standard_normal(phi_w.shape)))
    theta = rng.uniform(-np.pi, np.pi, 5)
    v_prev = 0.01 * rng.standard_normal((2, 5))
    out = []
    for kernels in ("numpy", "numba"):
        layer = WindowLayer(model, grid, cg, 5, 4.0, kernels=kernels, coupling="implicit",
                            dt=0.5, advect="explicit" if model.velocity == "local" else "none")
        assert layer.fused == (kernels == "numba")
        out.append(layer.explicit(phih.copy(), theta, v_prev, origin))
    ref, got = out
    close(got.Nh, ref.Nh)
    keys = ("vx", "vy") if model.velocity == "cell" else ("vcx", "vcy")
    for key in ("area", "Dxx", "Dxy") + keys:
        close(getattr(got, key), getattr(ref, key))


def test_recentre_is_an_exact_roll(rng):
    grid = Grid((30.0, 30.0), 1.0, planner="estimate", wisdom=False)
    cg = window_grid(grid, 30.0)
    W = Windows(grid, cg)
    phi_w, origin = W.discs(CENTRES, RADII, 1.5)
    phih = cg.rfft2(phi_w)
    ex, ey = cg.shift_axes(rng.uniform(-5, 5, 5), rng.uniform(-5, 5, 5))
    phih *= ey[:, :, None] * ex[:, None, :]
    cg.drop_nyquist(phih)
    before, c0 = W.to_grid(cg.irfft2(phih), origin), W.centres(phih, origin)
    moved = W.recentre(phih, origin)
    assert moved > 0
    dy, dx = W.offsets(phih)
    assert np.abs(dx).max() <= 1.0 and np.abs(dy).max() <= 1.0
    close(W.to_grid(cg.irfft2(phih), origin), before, 1e-12)
    close(W.centres(phih, origin), c0, 1e-12)


def test_adhesion_stabiliser_bound():
    """``omega (M_max - 1) <= gamma + 2 s`` (per-mode stability at any dt), and no
    stabiliser where few windows overlap."""
    m = Model()
    grid = Grid((108.0, 108.0), 1.0, planner="estimate", wisdom=False)
    for W, n in ((32.0, 233), (24.0, 233), (54.0, 233), (32.0, 20)):
        cg = window_grid(grid, W)
        s = adhesion_stabiliser(m, n, cg, grid)
        mean = n * W * W / 108.0 ** 2
        m_max = min(n, int(np.ceil(2 * mean)) + 1)
        assert m.omega * (m_max - 1) <= m.gamma + 2 * s + 1e-15
        assert s == 0.0 or m.omega * (m_max - 1) == pytest.approx(m.gamma + 2 * s)
    assert adhesion_stabiliser(m, 20, window_grid(grid, 32.0), grid) == 0.0


QUICK = {"cells.relax": 100.0, "time.duration": 20.0, "time.output_interval": 20.0}


def test_windowed_run_tracks_the_box_solver():
    """58 relaxed cells, 20 time units at dt = 0.5 from the same state: W = 32 stays
    within a few 1e-3 of the whole-box solver (measured: L2 2.1e-3, CoM 0.07; the box
    solver's own dt = 0.5 error against dt = 0.05 is 1.3e-3, CoM 0.05)."""
    base = make_scene(open("runs/quickstart.toml").read(), **QUICK)
    sim0, st0 = initial_state(base)
    phi0, theta0 = sim0.phi_on_box(st0), st0.theta.copy()
    box_sim, box = run_from(base, phi0, theta0, seed=5)
    win_sim, win = run_from(base.with_overrides({"numerics.window": 32.0}), phi0, theta0,
                              seed=5)
    assert win.phih.shape == (58, 32, 17)
    p_box, p_win = box_sim.phi_on_box(box), win_sim.phi_on_box(win)
    assert np.sqrt(np.mean((p_win - p_box) ** 2)) < 6e-3
    d = physics.minimum_image(np.array(win_sim.centres(win)) - np.array(box_sim.centres(box)),
                              54.0)
    assert np.abs(d).max() < 0.25
    # and it did move: the cells travelled further than that difference
    d0 = physics.minimum_image(np.array(box_sim.centres(box))
                               - np.array(physics.centre_of_mass(box_sim.grid.rfft2(phi0),
                                                                 box_sim.grid)), 54.0)
    assert np.abs(d0).max() > 4 * np.abs(d).max()


def test_stabiliser_keeps_crowded_windows_stable(monkeypatch):
    """Windows as large as the box put every cell over every point (M = 58): explicit
    adhesion without the stabiliser blows the tails up at dt = 0.5 (as on the whole box,
    where it is treated implicitly); with it the layer relaxes cleanly."""
    sc = make_scene(open("runs/quickstart.toml").read(),
                    **{"cells.relax": 40.0, "numerics.window": 54.0})
    sim, st = initial_state(sc)
    assert sim.layer.stab > 0
    lo = sim.evaluate(st).phi.min()
    assert lo > -0.02
    from spectralcells import windows

    monkeypatch.setattr(windows, "adhesion_stabiliser", lambda *args: 0.0)
    sim_off = Simulation(sc, passive=True)
    assert sim_off.layer.stab == 0.0
    assert np.allclose(sim_off.layer.lin_diag,
                       2.0 * sc.model.lam * sim_off.cell_grid.k2 * sc.model.gamma)
    st = sim_off.state_from_fields(sim.phi_on_box(st), st.theta, np.random.default_rng(0))
    st = sim_off.run(st, 80)
    assert sim_off.evaluate(st).phi.min() < 5 * lo


def test_windowed_checkpoint_round_trip_is_bit_identical(tmp_path):
    sc = make_scene(open("runs/quickstart.toml").read(),
                    **{"cells.relax": 5.0, "numerics.window": 24.0, "time.scheme": "sbdf2"})
    sim, st = initial_state(sc)
    st = sim.run(st, 12)
    path = ck.save(tmp_path / "c.npz", sc, st)
    whole = sim.run(st, 15)
    saved = ck.load(path).state
    assert saved.origin is not None and saved.step == 12
    sim2 = Simulation(sc)
    again = sim2.run(saved, 15)
    assert np.array_equal(again.phih, whole.phih)
    assert np.array_equal(again.origin, whole.origin)


def test_windowed_output_is_on_the_box(tmp_path):
    sc = make_scene(open("runs/quickstart.toml").read(),
                    **{"cells.relax": 5.0, "numerics.window": 24.0, "time.duration": 5.0,
                       "time.output_interval": 2.5})
    out = tmp_path / "w.nc"
    run_scene(sc, out, progress=False, png=False, quiet=True)
    ds = xr.open_dataset(out)
    assert ds.phi.shape == (3, 58, 54, 54)
    phi = ds.phi.isel(time=-1).values.astype(float)
    # each cell's field integrates to its recorded area, and peaks near its centre
    assert np.allclose((phi ** 2).sum(axis=(1, 2)), ds.area.isel(time=-1).values, rtol=1e-3)
    iy, ix = np.unravel_index(np.argmax(phi.reshape(58, -1), axis=1), (54, 54))
    dx = physics.minimum_image(ix - ds.com_x.isel(time=-1).values, 54.0)
    dy = physics.minimum_image(iy - ds.com_y.isel(time=-1).values, 54.0)
    assert np.hypot(dx, dy).max() < 4.0
    assert np.isfinite(ds.free_energy.values).all()
    # and a windowed run restarts from it: windows cut around the saved cells
    again = sc.with_overrides({"cells.init": "file", "cells.file": str(out),
                               "cells.relax": 0.0})
    sim, st = initial_state(again)
    assert st.phih.shape == (58, 24, 13)
    d = physics.minimum_image(np.array(sim.centres(st))
                              - np.array([ds.com_x.isel(time=-1).values,
                                          ds.com_y.isel(time=-1).values]), 54.0)
    assert np.abs(d).max() < 0.05     # float32 storage
    assert np.allclose(st.theta, ds.theta.isel(time=-1).values)
    ds.close()


@pytest.mark.parametrize("over, words", [
    ({"numerics.window": 60.0}, "larger than the box"),
    ({"numerics.window": 12.0}, "cannot hold a cell"),
    ({"numerics.window": -1.0}, "must be > 0"),
    ({"numerics.window": 48.0, "time.scheme": "sbdf2", "model.velocity": "local"},
     "gap of 6 .* narrower than a cell"),
    ({"numerics.window": 32.0, "model.velocity": "local", "numerics.advection": "translate"},
     "model.velocity = 'cell'"),
])
def test_bad_windows_are_refused(over, words):
    with pytest.raises(SceneError, match=words):
        make_scene(open("runs/quickstart.toml").read(), **over)


@pytest.mark.parametrize("path, over", [
    # rigid cells ran at gaps of 0 and 6, a centred cluster in the local formulation at
    # a gap of 4 (docs/reliability.md, "Windows nearly the size of the box")
    ("runs/quickstart.toml", {"numerics.window": 54.0, "time.scheme": "sbdf2"}),
    ("validation/scenes/seven_cells.toml", {"numerics.window": 32.0, "time.scheme": "sbdf2",
                                            "model.velocity": "local"}),
])
def test_large_windows_that_ran_are_accepted(path, over):
    sc = make_scene(open(path).read(), **over)
    assert sc.numerics.window == over["numerics.window"]


def test_windowed_free_energy_matches_box():
    sc = make_scene(open("runs/quickstart.toml").read(),
                    **{"cells.relax": 5.0, "numerics.window": 54.0})
    sim, st = initial_state(sc)
    from spectralcells.simulation import Frame
    fr = Frame(st, sim.evaluate(st), sim)
    m = sc.model
    ref = physics.free_energy(fr.phi_on_box(), sim.grid, m.lam, m.gamma, m.kappa, m.mu,
                              m.omega, sc.cells.radius)
    assert fr.free_energy() == pytest.approx(ref, rel=1e-10)


def test_window_guard_names_a_cell_that_outgrew_its_window():
    """Strong activity in windows of 16 (4 R) elongates cells to the windows' edges:
    the 'window' guard stops the run and asks for a larger window, while windows of 24
    carry the same layer without complaint (measured edge fractions 2e-2 and 7e-4)."""
    from spectralcells.guards import DivergenceGuard, SimulationDiverged
    from spectralcells.windows import window_edge_fraction

    over = {"cells.relax": 50.0, "model.zeta": 0.1, "model.alpha": 0.2,
            "numerics.window": 16.0, "guards.every": 5}
    sc = make_scene(open("runs/quickstart.toml").read(), **over)
    sim, st = initial_state(sc)
    with pytest.raises(SimulationDiverged, match="numerics.window than 16") as err:
        sim.run(st, 200, [DivergenceGuard.from_scene(sc)])
    assert err.value.check == "window"
    sc24 = sc.with_overrides({"numerics.window": 24.0})
    sim, st = initial_state(sc24)
    st = sim.run(st, 200, [DivergenceGuard.from_scene(sc24)])
    assert window_edge_fraction(sim.evaluate(st).phi).max() < 0.01


def test_preflight_counts_window_points_not_box_points(tmp_path, monkeypatch):
    """The large shipped scene (3728 cells, 432^2) needs ~100 GiB on the whole box and
    about 1 GiB on windows: a 24 GiB machine refuses the first (naming windows as the
    way out) and accepts the second."""
    import os
    from spectralcells import runner, scene as scene_mod

    monkeypatch.setattr(os, "sysconf", lambda key: {"SC_PAGE_SIZE": 4096,
                                                   "SC_PHYS_PAGES": 6 * 2 ** 20}[key])
    large = scene_mod.load("runs/large.toml")
    runner.preflight(large, tmp_path / "a.nc", force=False, resume=False)
    with pytest.raises(SceneError, match="numerics.window"):
        runner.preflight(large.with_overrides({"numerics.window": 0.0}), tmp_path / "b.nc",
                         force=False, resume=False)


def test_spatial_order_is_a_permutation_along_a_z_curve():
    from spectralcells.windows import spatial_order

    rng = np.random.default_rng(3)
    origin = rng.integers(0, 432, size=(500, 2))
    order = spatial_order(origin)
    assert np.array_equal(np.sort(order), np.arange(500))
    tiles = origin[order] // 16
    # consecutive cells are mostly in the same or a neighbouring tile
    jumps = np.abs(np.diff(tiles, axis=0)).max(axis=1)
    assert np.median(jumps) <= 1
    assert np.array_equal(spatial_order(origin), order)     # deterministic


def test_free_energy_on_windows_fused_equals_numpy_and_the_box(monkeypatch):
    """The windows' free energy by the fused kernel (one-cell integrals on each window,
    the pair integrals through sums on the box) equals its NumPy expressions to
    round-off in both precisions, and physics.free_energy of the same fields on the box
    to 3e-4 (the tails cut at the windows' edges, the windows' own spectra)."""
    from conftest import make_scene
    from spectralcells import kernels, physics
    from spectralcells.simulation import Frame, initial_state

    for dtype, rel in (("float64", 1e-12), ("float32", 1e-6)):
        s = make_scene("", **{"domain.size": [48.0, 48.0], "cells.count": 6,
                              "cells.radius": 4.0, "cells.relax": 5.0, "model.omega": 0.02,
                              "numerics.window": 24.0, "numerics.dtype": dtype})
        sim, st = initial_state(s)
        frame = Frame(st, sim.evaluate(st), sim)
        fused = frame.free_energy()
        with monkeypatch.context() as mp:
            mp.setattr(kernels, "AVAILABLE", False)
            numpy_ = frame.free_energy()
        assert fused == pytest.approx(numpy_, rel=rel)
        m = s.model
        box = np.asarray(frame.phi_on_box(np.float64))
        want = physics.free_energy(box, sim.grid, m.lam, m.gamma, m.kappa, m.mu, m.omega,
                                   s.cells.radius)
        assert fused == pytest.approx(want, rel=3e-4)


def test_embedding_in_larger_windows_keeps_the_box_fields(rng):
    """Window fields embedded in larger windows (a run that outgrew its windows going
    on from its checkpoint) are the same fields on the box, bit for bit, with windows
    that wrap round the box's edge too; smaller windows are refused."""
    grid = Grid((30.0, 30.0), 1.0, planner="estimate", wisdom=False)
    small = Windows(grid, window_grid(grid, 12.0))
    large = Windows(grid, window_grid(grid, 20.0))
    phi = rng.uniform(0.0, 1.0, (4, 12, 12))
    origin = np.array([[0, 0], [25, 3], [7, 27], [29, 29]])
    grown, moved = large.embed(phi, origin)
    assert grown.shape == (4, 20, 20) and moved.dtype == origin.dtype
    assert np.array_equal(moved, (origin - 4) % 30)
    assert np.array_equal(large.to_grid(grown, moved), small.to_grid(phi, origin))
    with pytest.raises(ValueError, match="do not fit"):
        small.embed(grown, moved)


GROW = {"cells.relax": 50.0, "model.zeta": 0.08, "model.alpha": 0.2, "numerics.window": 16.0,
        "guards.every": 5, "time.duration": 60.0, "time.output_interval": 5.0,
        "output.checkpoint_interval": 10.0, "time.scheme": "sbdf2"}


@pytest.mark.parametrize("window, grown_to, shape", [
    (24.0, "windows grown from 16 to 24", (58, 24, 13)),
    (0.0, "windows of 16 grown to the whole box", (58, 54, 28))])
def test_a_run_that_outgrew_its_windows_goes_on_from_its_checkpoint_on_larger_ones(
        tmp_path, window, grown_to, shape):
    """The layer of the window guard's test (at zeta = 0.08, SBDF2) outgrows windows of
    16 at t = 32.5. Resumed with windows of 24, or on the whole box, it goes on from its
    checkpoint at t = 30:
    the grown
    state is the checkpoint's on the box (up to the Nyquist modes every start drops),
    SBDF2 starts afresh (its past level is of the old windows), the frames before the
    checkpoint stay as they were, the run ends at its duration with every guard
    holding, and the output's history says where the windows grew. Smaller windows
    are refused."""
    from spectralcells.guards import SimulationDiverged

    sc = make_scene(open("runs/quickstart.toml").read(), **GROW)
    out = tmp_path / "grow.nc"
    with pytest.raises(SimulationDiverged, match="numerics.window than 16") as err:
        run_scene(sc, out, progress=False, png=False, quiet=True)
    assert err.value.check == "window"
    saved = ck.load(ck.checkpoint_path(out))
    assert saved.state.time == 30.0 and len(saved.state.history.levels) == 1
    with xr.open_dataset(out) as ds:
        before = ds["com_x"].sel(time=slice(0, 25)).values.copy()

    sc24 = sc.with_overrides({"numerics.window": window})
    assert ck.window_growth(saved.scene_toml, sc24) == (16.0, window)
    assert ck.differences(saved.scene_toml, sc24) == []
    sim24 = Simulation(sc24)
    grown = ck.grow_windows(saved, sim24).state
    assert grown.phih.shape == shape and grown.history.levels == []
    close(sim24.phi_on_box(grown), Simulation(sc).phi_on_box(saved.state), 1e-6)
    assert np.array_equal(grown.theta, saved.state.theta)
    assert grown.rng.bit_generator.state == saved.state.rng.bit_generator.state

    run_scene(sc24, out, resume=True, progress=False, png=False, quiet=True)
    with xr.open_dataset(out) as ds:
        assert float(ds.time[-1]) == 60.0 and ds.sizes["time"] == 13
        assert np.array_equal(ds["com_x"].sel(time=slice(0, 25)).values, before)
        assert f"({grown_to} at t = 30)" in ds.attrs["history"]
        assert f"window = {window}" in ds.attrs["scene_toml"]
    longer = {"time.duration": 80.0}
    refused = f"numerics.window = 16.0 differs from the checkpoint's {window}"
    with pytest.raises(SceneError, match=refused):
        run_scene(sc.with_overrides(longer), out, resume=True, progress=False, png=False,
                  quiet=True)


def test_a_relaxation_grows_its_windows_and_keeps_the_run_generator():
    """A checkpoint written in the relaxation grows as the run's does: the
    relaxation's state is the grown one, the run's generator (drawn after placement)
    and the angles it carries are kept."""
    from spectralcells.simulation import Relaxation

    sc = make_scene(open("runs/quickstart.toml").read(),
                    **{"cells.relax": 5.0, "numerics.window": 16.0})
    sim, st = initial_state(sc)
    run_rng = np.random.default_rng(7)
    saved = ck.Checkpoint(scene_toml=scene_toml(sc), state=st,
                          relaxation=Relaxation(st, run_rng, None))
    sim24 = Simulation(sc.with_overrides({"numerics.window": 24.0}))
    grown = ck.grow_windows(saved, sim24)
    assert grown.phase == "relax" and grown.relaxation.state is grown.state
    assert grown.state.phih.shape == (58, 24, 13)
    assert grown.relaxation.rng is run_rng
    close(sim24.phi_on_box(grown.state), sim.phi_on_box(st), 1e-6)


def test_the_window_check_asks_for_windows_that_leave_a_gap_to_their_image():
    """The window check's remedy: 1.5 times the window, but at most the box less five
    radii (the paper's box of 108 at windows of 64: 88, not 96, which diverged), and the
    whole box where no larger window leaves that gap."""
    from spectralcells.guards import larger_window

    assert larger_window(64.0, 108.0, 4.0) == 88.0
    assert larger_window(16.0, 54.0, 4.0) == 24.0
    assert larger_window(32.0, 432.0, 4.0) == 48.0
    assert larger_window(36.0, 54.0, 4.0) == 0.0


def test_the_command_line_resumes_an_outgrown_run_on_the_windows_its_message_names(
        tmp_path, capsys):
    """``spectralcells run`` stopped by the window check (exit 1) says which windows to
    take and that ``--resume`` goes on from the checkpoint there; the resume with that
    one ``--set`` (the run's other ``--set`` values come from its checkpoint) exits 0."""
    from spectralcells.cli import main

    scene = tmp_path / "q.toml"
    scene.write_text(open("runs/quickstart.toml").read())
    out = tmp_path / "q.nc"
    sets = [a for k, v in {**GROW, "numerics.planner": "estimate",
                           "numerics.wisdom": "false"}.items()
            for a in ("--set", f"{k}={v}")]
    common = ["--out", str(out), "--no-progress", "--no-png"]
    assert main(["run", str(scene)] + sets + common) == 1
    err = capsys.readouterr().err
    assert "numerics.window than 16 (e.g. 24; with --resume the run goes on from its last " \
           "checkpoint on the larger windows)" in err
    assert main(["run", str(scene), "--resume", "--set", "numerics.window=24"] + common) == 0
    with xr.open_dataset(out) as ds:
        assert float(ds.time[-1]) == 60.0
        assert "(windows grown from 16 to 24 at t = 30)" in ds.attrs["history"]


def test_a_relaxation_stopped_on_small_windows_goes_on_on_grown_ones(tmp_path):
    """A run stopped in its relaxation on windows of 16 and resumed on 24 finishes the
    relaxation on the grown windows and runs: its relaxed layer is the one a relaxation
    on 24 from the start gives, within what the smaller windows' first half changed
    (measured rms 3.9e-4 of phi). A relaxation that went on from the old windows'
    spectra (the runner's bug this guards) blew up at once (phi -58 to 73)."""
    from conftest import StopAt, Stopped
    from spectralcells.simulation import start_relaxation

    over = {"cells.relax": 20.0, "numerics.window": 16.0, "time.duration": 2.0,
            "time.output_interval": 1.0, "output.checkpoint_interval": 2.0}
    sc = make_scene(open("runs/quickstart.toml").read(), **over)
    out = tmp_path / "r.nc"
    sim = Simulation(sc)
    rel = start_relaxation(sc, sim.geometry)
    saver = ck.Checkpointer(ck.checkpoint_path(out), sc, sc.relaxation_scene().checkpoint_every,
                            relaxation=rel)
    with pytest.raises(Stopped):
        initial_state(sc, sim, [saver, StopAt(21)], relaxation=rel)
    assert ck.load(ck.checkpoint_path(out)).phase == "relax"
    sc24 = sc.with_overrides({"numerics.window": 24.0})
    run_scene(sc24, out, resume=True, progress=False, png=False, quiet=True)
    ref = tmp_path / "ref.nc"
    run_scene(sc24, ref, progress=False, png=False, quiet=True)
    with xr.open_dataset(out) as a, xr.open_dataset(ref) as b:
        assert "windows grown from 16 to 24 at relaxation t = 10" in a.attrs["history"]
        pa, pb = a["phi"].values[0], b["phi"].values[0]
        assert -0.05 < pa.min() and pa.max() < 1.5   # squeezed cells lift their bulk
        rms = np.sqrt(np.mean((pa - pb) ** 2))
        assert rms < 1e-3, rms
