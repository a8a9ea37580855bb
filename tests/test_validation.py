"""Validation (issue 3): the spectral solver against the independent finite-difference
reference on the two smallest scenes, spectral convergence in space, scheme orders in
time. Coarse grids and short times keep the file well under a minute."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))

import fd_reference as fd  # noqa: E402
from _common import (append_row, com_error, fourier_resample, initial_fields,  # noqa: E402
                     load_scene, order, phi_error, run_fd, run_spectral)

QUICK = {"numerics.planner": "estimate", "numerics.wisdom": False}


def _scene(name, **kw):
    over = dict(QUICK)
    over.update({k.replace("__", "."): v for k, v in kw.items()})
    return load_scene(name, over)


def _spectral(name, h, dt, scheme="sbdf2", **kw):
    s = _scene(name, domain__spacing=h, time__dt=dt, time__scheme=scheme, **kw)
    return run_spectral(s, *initial_fields(s))


def _fd(name, h, dt, **kw):
    s = _scene(name, domain__spacing=h, time__dt=dt, **kw)
    return run_fd(s, *initial_fields(s))


def test_fd_reference_shares_no_physics_with_the_solver():
    code = ("import sys; sys.path.insert(0, 'validation'); import fd_reference; "
            "print(' '.join(sorted(m for m in sys.modules if m.startswith('spectralcells'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout.split()
    # the TOML reader (tomllib or tomli) is no physics
    assert set(out) <= {"spectralcells", "spectralcells.scene", "spectralcells._toml"}, out


def test_append_row_refuses_a_row_that_would_shift_the_columns(tmp_path):
    path = tmp_path / "rows.csv"
    append_row(path, {"a": 1, "b": 2})
    append_row(path, {"a": 3, "b": 4})
    with pytest.raises(ValueError, match="columns"):
        append_row(path, {"a": 5, "b": 6, "c": 7})
    assert path.read_text() == "a,b\n1,2\n3,4\n"


def test_fourier_resample_is_exact_for_band_limited_fields():
    x = np.arange(16) / 16 * 2 * np.pi
    f = (np.cos(3 * x)[None, :] * np.sin(2 * x)[:, None] + 0.3 * np.cos(8 * x)[None, :])[None]
    up = fourier_resample(f, (32, 32))
    x2 = np.arange(32) / 32 * 2 * np.pi
    exact = np.cos(3 * x2)[None, :] * np.sin(2 * x2)[:, None] + 0.3 * np.cos(8 * x2)[None, :]
    assert np.allclose(up[0], exact, atol=1e-12)          # the Nyquist cosine included
    assert np.allclose(fourier_resample(up, (16, 16)), f - 0.3 * np.cos(8 * x)[None, None, :],
                       atol=1e-12)                         # truncation drops the Nyquist mode


def test_fd_operators_are_second_order():
    for n in (32, 64):
        h = 2 * np.pi / n
        x = np.arange(n) * h
        f = np.sin(x)[None, None, :] * np.cos(2 * x)[None, :, None]
        lap_err = np.abs(fd.laplacian(f, h) + 5 * f).max()
        gx, gy = fd.gradient(f, h)
        g_err = np.abs(gx - np.cos(x)[None, None, :] * np.cos(2 * x)[None, :, None]).max()
        if n == 64:
            assert lap_prev / lap_err == pytest.approx(4.0, rel=0.05)
            assert g_prev / g_err == pytest.approx(4.0, rel=0.05)
        lap_prev, g_prev = lap_err, g_err


@pytest.mark.parametrize("scene,velocity", [("one_cell", "local"), ("two_cells", "cell"),
                                            ("two_cells", "local")])
def test_spectral_and_fd_agree_within_the_fd_error(scene, velocity):
    """FD at h = 1 and 1/2 against a spectral run at h = 1/2 (converged to ~1e-6, far
    below the FD errors): the FD error is what Richardson extrapolation of the two FD
    runs predicts, and it falls at second order. A sign error in either implementation
    would leave an O(1) disagreement that does not shrink with h."""
    kw = {"model__velocity": velocity, "time__duration": 20.0, "time__output_interval": 10.0}
    ref = _spectral(scene, 0.5, 0.05, **kw)
    coarse = _fd(scene, 1.0, 0.05, **kw)
    fine = _fd(scene, 0.5, 0.025, **kw)
    e1, e2 = phi_error(coarse, ref), phi_error(fine, ref)
    richardson = phi_error(coarse, fine) * 4.0 / 3.0        # estimate of the h = 1 FD error
    assert e1 == pytest.approx(richardson, rel=0.25)
    assert order(e1, e2) == pytest.approx(2.0, abs=0.3)
    assert e2 < 0.01
    size = _scene(scene).domain.size
    assert com_error(fine, ref, size) <= max(0.3 * com_error(coarse, ref, size), 1e-12)


@pytest.mark.parametrize("mode", ["velocity", "shape"])
def test_polarity_rules_agree_between_fd_and_spectral(mode):
    """Seven cells with a strong polarity coupling (J_pol = 2: the polarities turn by up
    to ~3.4 rad in 20 time units): FD converges at second order to the spectral
    solution, so both implement the same rule with the same signs."""
    kw = {"model__polarity__mode": mode, "model__polarity__J_pol": 2.0,
          "time__duration": 10.0, "time__output_interval": 5.0}
    ref = _spectral("seven_cells", 0.5, 0.05, **kw)
    e1 = phi_error(_fd("seven_cells", 1.0, 0.05, **kw), ref)
    e2 = phi_error(_fd("seven_cells", 0.5, 0.05, **kw), ref)
    assert order(e1, e2) == pytest.approx(2.0, abs=0.35), (e1, e2)


def test_spectral_error_drops_tenfold_per_halving_of_h():
    """One cell, SBDF2, the same dt everywhere (its time error is common to all runs):
    against h = 1/8 the error of h = 1, 1/2, 1/4 falls by far more than 10x per halving."""
    kw = {"model__velocity": "local", "time__duration": 10.0, "time__output_interval": 5.0}
    runs = [_spectral("one_cell", h, 0.1, **kw) for h in (1.0, 0.5, 0.25, 0.125)]
    errs = [phi_error(r, runs[-1]) for r in runs[:-1]]
    assert errs[0] < 3e-3                                   # already good at the paper's h
    for a, b in zip(errs, errs[1:]):
        assert a / b > 10.0, errs


@pytest.mark.parametrize("scheme,advection,expected", [
    ("sbdf1", "translate", 1.0), ("sbdf2", "translate", 2.0), ("sbdf2", "explicit", 2.0),
    ("cnab2", "explicit", 2.0), ("cnab2", "translate", 2.0)])
def test_time_order_of_the_schemes(scheme, advection, expected):
    """Two cells pushed together (adhesion implicit, polarity fixed): errors at
    dt = 0.2, 0.1 against dt = 0.0125 (SBDF2) on the same grid. CNAB2 with translation
    was first order until 483e886 (the implicit adhesion acted on per-cell shifted
    levels); this case guards that fix."""
    kw = {"time__duration": 20.0, "time__output_interval": 10.0}
    ref = _spectral("two_cells", 1.0, 0.0125, "sbdf2", **kw)
    errs = [phi_error(_spectral("two_cells", 1.0, dt, scheme, numerics__advection=advection,
                                **kw), ref) for dt in (0.2, 0.1)]
    assert order(*errs) == pytest.approx(expected, abs=0.3), errs


def test_fd_output_is_the_solver_format_and_passive_energy_decreases(tmp_path):
    import xarray as xr
    from spectralcells import scene as scene_mod

    s = _scene("two_cells", model__alpha=0.0, time__duration=10.0, time__output_interval=1.0)
    res = fd.run(s, *initial_fields(s), energy=True)
    assert np.all(np.diff(res.free_energy) < 0)             # passive: a gradient flow
    path = tmp_path / "fd.nc"
    fd.write_netcdf(res, s, path)
    with xr.open_dataset(path) as ds:
        assert ds.phi.dims == ("time", "cell", "y", "x")
        assert ds.phi.shape == (11, 2) + s.domain.shape
        assert np.allclose(ds.phi.isel(time=-1).values, res.phi[-1], atol=1e-6)
        assert np.allclose(ds.com_x.values, np.asarray(res.com_x))
        assert scene_mod.loads(ds.attrs["scene_toml"]) == scene_mod.loads(scene_mod.to_toml(s))
        assert ds.attrs["model_kappa"] == s.model.kappa


def _checkpoint_and_longer_run(tmp_path, cells, zeta, alpha, until):
    """A small layer (SBDF1 at dt = 0.5, relaxed 20) run to t = 20, its checkpoint's
    path, and the same run carried on to ``until`` (``short.nc``'s twin ``long.nc``):
    what a restart from that checkpoint at the run's own step must reproduce."""
    from spectralcells import checkpoint as ck
    from spectralcells.runner import run_scene
    from conftest import make_scene

    over = {"domain.size": [32, 32], "cells.count": cells, "cells.relax": 20, "seed": 3,
            "time.dt": 0.5, "time.scheme": "sbdf1", "time.output_interval": 10,
            "model.zeta": zeta, "model.alpha": alpha, "output.checkpoint_interval": 20}
    short, long_ = tmp_path / "short.nc", tmp_path / "long.nc"
    for path, duration in ((short, 20), (long_, until)):
        run_scene(make_scene("", **over, **{"time.duration": duration}), path,
                  progress=False, png=False, quiet=True)
    return ck.checkpoint_path(short), long_


def test_spike_check_restarts_on_the_runs_own_trajectory(tmp_path):
    """validation/spike_check.py restarted from a run's checkpoint at the run's own step
    (SBDF1 keeps no history) follows that run: the median cell speed it reports at
    t = 30 and 40 is the one a longer run from the same start writes there (one step off
    would differ by 5e-4), and a calm layer's spike measure stays far below the guard's
    15."""
    import xarray as xr

    import spike_check

    ckpt, long_ = _checkpoint_and_longer_run(tmp_path, 6, 0.01, 0.02, 40)
    rows = spike_check.follow(ckpt, 0.5, 40.0)
    assert [float(r["time"]) for r in rows] == [30.0, 40.0]
    with xr.open_dataset(long_) as ds:
        for r in rows:
            v = ds.sel(time=float(r["time"]))
            median = float(np.median(np.hypot(v.vel_x, v.vel_y)))
            assert float(r["speed_median"]) == pytest.approx(median, rel=2e-5)   # a step: 5e-4
    assert all(float(r["spike_max"]) < 15 for r in rows)


def test_step_effect_branch_at_the_runs_own_step_is_the_run(tmp_path):
    """validation/step_effect.py restarted from a run's checkpoint at the run's own step
    (SBDF1: no history to drop) writes the frames the run writes itself after it, and
    its record reads the same observables over the stretch; at half the step it starts
    from the same state and then departs (its frames differ at t = 40)."""
    import xarray as xr

    import step_effect
    from spectralcells import analysis as an

    # eight cells driven hard enough to change neighbours within the stretch (rate 0.2)
    ckpt, long_ = _checkpoint_and_longer_run(tmp_path, 8, 0.0, 0.1, 60)
    same, half = tmp_path / "same.nc", tmp_path / "half.nc"
    step_effect.branch(ckpt, 0.5, 60.0, same, progress=False)
    step_effect.branch(ckpt, 0.25, 60.0, half, progress=False)
    with xr.open_dataset(long_) as run, xr.open_dataset(same) as b, \
            xr.open_dataset(half) as h:
        assert list(b.time.values) == [20.0, 30.0, 40.0, 50.0, 60.0] == list(h.time.values)
        ref = run.sel(time=b.time)
        for v in ("com_x", "com_y", "vel_x", "D_xx"):
            np.testing.assert_allclose(b[v].values, ref[v].values, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(h.com_x.values[0], ref.com_x.values[0], rtol=1e-12)
        assert np.abs(h.vel_x.values[2] - ref.vel_x.values[2]).max() > 1e-6
        a, c = an.summary(ref, t_min=20, t_max=60), an.summary(b, t_min=20, t_max=60)
        assert a["deformation"] == pytest.approx(c["deformation"], rel=1e-9)
        assert a["speed"] == pytest.approx(c["speed"], rel=1e-9)
        assert a["rearrangement_rate"] == c["rearrangement_rate"] > 0


def test_refined_spectra_are_the_same_fields_on_a_finer_grid():
    """validation/refine_check.py's zero-padding: the refined fields at every other
    point of the finer grid are the coarse fields, to round-off, and between them the
    band-limited interpolant (a smooth disc stays within its range)."""
    from refine_check import refined
    from spectralcells.grid import Grid
    from spectralcells.initial import disc_fields

    coarse = Grid((24.0, 20.0), 1.0, planner="estimate", wisdom=False)
    fine = Grid((24.0, 20.0), 0.5, planner="estimate", wisdom=False)
    phi = disc_fields(coarse, [(8.0, 9.0), (15.5, 11.0)], [4.0, 3.5], 1.5)
    phih = coarse.drop_nyquist(coarse.rfft2(phi))
    back = coarse.irfft2(phih)
    f = fine.irfft2(refined(phih))
    assert f.shape == (2, 40, 48)
    np.testing.assert_allclose(f[:, ::2, ::2], back, atol=1e-12)
    assert f.max() < 1.02 and f.min() > -0.02
    # the finer grid's own transform gives back the padded spectra
    np.testing.assert_allclose(fine.rfft2(f), refined(phih), atol=1e-9)


def test_the_step_profile_lists_the_passes_that_only_two_threads_run():
    """At two threads the point cover is a pass of its own that one thread does inside
    the local rate: the table lists it and leaves nothing unattributed (it had read the
    two-thread-only passes as "the rest")."""
    import step_profile

    one = {"step": 10.0, "kernels:local_rate": 6.0, "model:_fields": 4.0}
    many = {"step": 6.5, "kernels:local_rate": 3.0, "model:_fields": 2.5,
            "kernels:cover": 1.0}
    rows = step_profile.profile_rows(one, many, 2)
    by_name = {r["function"]: r for r in rows}
    cover = by_name["kernels:cover (one thread: inside kernels:local_rate)"]
    assert (cover["ms_1"], cover["ms_2"], cover["speedup"]) == ("0.000", "1.000", "")
    assert rows[0]["function"] == "whole step (wall)" and rows[0]["speedup"] == "1.54"
    assert rows[-1]["function"].startswith("the rest")
    assert (rows[-1]["ms_1"], rows[-1]["ms_2"]) == ("0.000", "0.000")
    assert [r["function"] for r in rows[1:3]] == ["kernels:local_rate", "model:_fields"]


def test_grow_check_follows_a_checkpoint_on_grown_windows(tmp_path):
    """validation/grow_check.py: a relaxed layer's checkpoint on windows of 16 followed on
    its own windows (0: as it is) and grown to 24, a row every two steps, each naming
    the windows; the grid-scale measure of a healthy layer stays below 1 on both."""
    import grow_check
    from conftest import make_scene
    from spectralcells import checkpoint as ck
    from spectralcells.simulation import initial_state

    sc = make_scene(open(ROOT / "runs" / "quickstart.toml").read(),
                    **{"cells.relax": 10.0, "numerics.window": 16.0})
    sim, st = initial_state(sc)
    path = ck.save(tmp_path / "c.ckpt.npz", sc, sim.run(st, 4))
    own = grow_check.follow(path, 0.0, 4, every=2)
    grown = grow_check.follow(path, 24.0, 4, every=2)
    assert [r["window"] for r in own] == ["16", "16"]
    assert [(r["window"], r["from_window"], r["time"]) for r in grown] == \
        [("24", "16", "3"), ("24", "16", "4")]
    assert all(0 < float(r["grid_scale_max"]) < 1 for r in own + grown)
