"""The accuracy guard (spectralcells.accuracy): the step-doubling estimate has the
scheme's order, works on windows, never touches the run, stops a run whose step is
too large with one line, and warns at the start of a run beyond the accurate range."""
import math

import netCDF4
import numpy as np
import pytest

from conftest import make_scene
from spectralcells import scene as S
from spectralcells.accuracy import (ACCURATE_DT, AccuracyGuard, StepDoubling, copy_state,
                                    relative_l2)
from spectralcells.cli import main
from spectralcells.simulation import initial_state

# 6 active cells on a small box; the polarity noise is off where the order is measured
# (a two-level scheme's estimate also sees the noise of the last increment)
SCENE = """
name = "acc"
seed = 3
[domain]
size = [32, 32]
[time]
dt = 0.25
duration = 20
output_interval = 2
[cells]
count = 6
relax = 10
[model]
alpha = 0.05
zeta = 0.02
[model.polarity]
mode = "velocity"
D_pol = 0.05
[output]
checkpoint_interval = 0
"""


def estimate(scheme, dt, **extra):
    """The estimate from the state at t = 2 of SCENE at ``dt`` without noise."""
    s = make_scene(SCENE, **{"time.scheme": scheme, "time.dt": dt,
                             "model.polarity.D_pol": 0.0, **extra})
    sim, st = initial_state(s)
    st = sim.run(st, round(2 / dt))
    return StepDoubling(sim).measure(st), sim, st


@pytest.mark.parametrize("scheme,p", [("sbdf1", 1), ("sbdf2", 2), ("cnab2", 2)])
def test_estimate_scales_like_dt_to_the_order(scheme, p):
    """Measured: SBDF1 0.87 and 0.92 between dt = 0.2, 0.1, 0.05; SBDF2 and CNAB2
    1.90 and 1.94."""
    e = [estimate(scheme, dt)[0] for dt in (0.2, 0.1, 0.05)]
    orders = np.log2(np.array(e[:-1]) / np.array(e[1:]))
    assert np.all(np.abs(orders - p) < 0.25), orders


def test_on_windows_the_estimate_is_the_box_one_and_the_origin_is_copied():
    box = estimate("sbdf2", 0.1)[0]
    win, sim, st = estimate("sbdf2", 0.1, **{"numerics.window": 22})
    assert st.origin is not None
    # measured 13 %: the cells relax a little differently on windows
    assert win == pytest.approx(box, rel=0.25)
    c = copy_state(st)
    assert c.origin is not st.origin and np.array_equal(c.origin, st.origin)
    # a window moved by whole points, with its field rolled back, is the same cell
    g = sim.cell_grid
    shift = np.zeros_like(st.origin)
    shift[0] = (2, -3)
    rolled = st.phih * g.shift_factors(-shift[:, 1] * g.h, -shift[:, 0] * g.h)
    moved = (st.origin + shift) % np.array(sim.grid.shape)
    assert relative_l2(g, st.phih, rolled, st.origin, moved, sim.grid.shape) < 1e-12
    assert relative_l2(g, st.phih, rolled, st.origin, st.origin, sim.grid.shape) > 1e-2


@pytest.mark.parametrize("extra", [{"time.scheme": "sbdf2"},
                                   {"numerics.window": 24}], ids=["sbdf2", "windows"])
def test_measuring_leaves_the_state_untouched(extra):
    s = make_scene(SCENE, **extra)
    sim, st = initial_state(s)
    st = sim.run(st, 8)
    before = copy_state(st)
    StepDoubling(sim).measure(st)
    assert np.array_equal(st.phih, before.phih) and np.array_equal(st.theta, before.theta)
    for a, b in zip(st.history.levels, before.history.levels):
        assert np.array_equal(a.uh, b.uh) and np.array_equal(a.Nh, b.Nh)
    assert st.origin is None or np.array_equal(st.origin, before.origin)


def read(path):
    """Every variable of an output but the guard's own."""
    with netCDF4.Dataset(path) as ds:
        return {v: np.ma.filled(ds[v][:].astype(float), np.nan) for v in ds.variables
                if v != "step_error"}


@pytest.mark.parametrize("extra", [{"time.scheme": "sbdf2"}, {"numerics.window": 24}],
                         ids=["sbdf2-noise", "windows"])
def test_run_is_bit_identical_with_the_guard_on_or_off(tmp_path, extra):
    from spectralcells.runner import run_scene

    out = {}
    for every in (0, 4):
        s = make_scene(SCENE, **{"guards.accuracy_every": every, **extra})
        out[every] = tmp_path / f"e{every}.nc"
        run_scene(s, out[every], progress=False, png=False, quiet=True)
    off, on = read(out[0]), read(out[4])
    assert set(off) == set(on)
    for v in off:
        assert np.array_equal(off[v], on[v], equal_nan=True), v
    with netCDF4.Dataset(out[0]) as ds:
        assert "step_error" not in ds.variables
    with netCDF4.Dataset(out[4]) as ds:
        e = np.ma.filled(ds["step_error"][:], np.nan)
        # checked every 8 steps (4 rounded up to the output interval of 8 steps), on
        # every frame; SBDF2's first step is its one-level start-up: no check at t = 0
        assert e.size == 11 and np.all(np.isfinite(e[1:]))
        assert np.isnan(e[0]) == (extra.get("time.scheme") == "sbdf2")
        assert ds["step_error"].units == "1" and "step doubling" in ds["step_error"].long_name


def scene_file(tmp_path):
    p = tmp_path / "acc.toml"
    p.write_text(SCENE)
    return p


def test_guard_stops_a_large_dt_with_one_line_and_keeps_the_good_frames(tmp_path, capsys):
    """dt = 2 (default guards.accuracy): about 0.12 per unit time; dt = 0.25: at most
    1.2e-3 (at t = 0, falling)."""
    f, out = scene_file(tmp_path), tmp_path / "a.nc"
    common = ["--out", str(out), "--force", "--no-png", "--no-progress",
              "--set", "guards.accuracy_every=4"]
    assert main(["run", str(f), "--set", "time.dt=0.25"] + common) == 0
    assert "accuracy" not in capsys.readouterr().err
    assert main(["run", str(f), "--set", "time.dt=2"] + common) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 2 and lines[0].startswith("spectralcells: warning: time.dt = 2")
    stop = lines[1]
    assert stop.startswith("spectralcells: run stopped: check 'accuracy' failed")
    assert "at t = 8 (run, step 4)" in stop and "guards.accuracy = 0.06" in stop
    assert "keeps 4 good frames" in stop
    with netCDF4.Dataset(out) as ds:
        assert len(ds["time"]) == 4 and ds["time"][-1] == 6
        e = np.ma.filled(ds["step_error"][:], np.nan)
        assert e[0] > 0.06 and np.isnan(e[1:]).all()   # the start check warns, never stops


def test_warning_at_the_start_beyond_the_accurate_dt(tmp_path, capsys):
    f, out = scene_file(tmp_path), tmp_path / "w.nc"
    common = ["--out", str(out), "--force", "--no-png", "--no-progress",
              "--set", "guards.accuracy=1e9"]
    assert ACCURATE_DT["sbdf2"] == 1.0
    assert main(["run", str(f), "--set", "time.dt=1", "--set", "time.scheme=sbdf2"]
                + common) == 0
    assert capsys.readouterr().err == ""
    assert main(["run", str(f), "--set", "time.dt=1.25", "--set", "time.duration=20",
                 "--set", "time.output_interval=2.5", "--set", "cells.relax=10",
                 "--set", "time.scheme=sbdf2"] + common) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("spectralcells: warning: time.dt = 1.25 is beyond the largest "
                             "accurate step of sbdf2 (1): the measured step error is ")
    measured = float(err[0].split("step error is ")[1].split()[0])
    assert 0 < measured < 1


def test_guard_from_scene_and_bad_keys():
    s = make_scene(SCENE)
    g = AccuracyGuard.from_scene(s)
    assert g.period == 200 and g.threshold == 0.06 and g.accurate_dt == ACCURATE_DT["sbdf1"]
    # rounded up to whole output intervals (8 steps at dt = 0.25)
    assert AccuracyGuard.from_scene(make_scene(SCENE, **{"guards.accuracy_every": 5})).period == 8
    assert AccuracyGuard.from_scene(make_scene(SCENE, **{"guards.accuracy_every": 0})) is None
    for key, val in (("guards.accuracy", 0), ("guards.accuracy", -1e-3),
                     ("guards.accuracy_every", -1)):
        with pytest.raises(S.SceneError, match=key.split(".")[1]):
            make_scene(SCENE, **{key: val})
    assert math.isnan(g.estimate_at(3))
