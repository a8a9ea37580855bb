"""Reliability: checkpoints and bit-identical resume (after SIGKILL and SIGTERM), and
guards that stop a broken run naming the check, the cell, the time and a remedy."""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from conftest import make_scene
from spectralcells import checkpoint as ck
from spectralcells import scene as S
from spectralcells.cli import main
from spectralcells.guards import (DivergenceGuard, SimulationDiverged, grid_scale_ratio,
                                  leak_fraction, spectral_shells, velocity_jitter,
                                  velocity_spike)
from spectralcells.runner import run_scene
from spectralcells.simulation import Frame, Simulation, initial_state

# 8 active cells, SBDF2 with exact translation: the history (two levels, velocities)
# and the polarity noise must all be restored for a resume to be bit-identical.
SCENE = """
name = "resume"
seed = 3
[domain]
size = [32, 32]
[time]
dt = 0.25
duration = 300
scheme = "sbdf2"
output_interval = 1
[cells]
count = 8
relax = 5
[model]
alpha = 0.05
zeta = 0.02
[model.polarity]
mode = "velocity"
D_pol = 0.05
[numerics]
planner = "estimate"
wisdom = false
[output]
checkpoint_interval = 10
"""
VARIABLES = ("phi", "time", "com_x", "com_y", "vel_x", "vel_y", "theta", "area", "D_xx",
             "D_xy", "free_energy", "contact_start", "contact_count")
RECORD = ("contact_i", "contact_j", "contact_length")   # the neighbour record's pairs


def read(path):
    with netCDF4.Dataset(path) as ds:
        out = {v: np.ma.filled(ds[v][:].astype(float), np.nan) for v in VARIABLES}
        # the pairs of complete frames (a killed run may have written part of the next)
        end = int(np.nansum(out["contact_count"][np.isfinite(out["time"])
                                                 & (out["time"] < 1e30)]))
        out.update({v: np.ma.filled(ds[v][:end].astype(float), np.nan) for v in RECORD})
    return out


def assert_identical(a, b):
    for v in VARIABLES + RECORD:
        assert a[v].shape == b[v].shape, v
        assert np.array_equal(a[v], b[v], equal_nan=True), f"{v} differs"


def _uninterrupted(tmp_path_factory, name, text):
    """``(scene file, output variables)`` of an uninterrupted run of ``text``."""
    d = tmp_path_factory.mktemp(name)
    scene_file = d / f"{name}.toml"
    scene_file.write_text(text)
    out = d / "ref.nc"
    run_scene(S.load(scene_file), out, progress=False, png=False, quiet=True)
    return scene_file, read(out)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of SCENE."""
    return _uninterrupted(tmp_path_factory, "resume", SCENE)


def _start(scene_file, out):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1]))
    return subprocess.Popen([sys.executable, "-m", "spectralcells", "run", str(scene_file),
                             "--out", str(out), "--no-progress", "--no-png"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def _wait_for_checkpoint(proc, path, min_step, timeout=60.0):
    """Poll the (atomically replaced) checkpoint until it is at ``min_step`` or later."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail(f"run ended before it could be interrupted: {proc.stderr.read()}")
        if path.exists():
            try:
                with np.load(path) as z:
                    if int(z["step"]) >= min_step:
                        return int(z["step"])
            except (OSError, ValueError):
                pass
        time.sleep(0.02)
    proc.kill()
    pytest.fail("no checkpoint appeared")


def _sigterm(scene_file, out, ckpt, min_step):
    """Start a run and stop it with SIGTERM once its checkpoint has reached
    ``min_step``: it must exit 143 with a hint to ``--resume`` and no traceback."""
    proc = _start(scene_file, out)
    _wait_for_checkpoint(proc, ckpt, min_step=min_step)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "SIGTERM" in err and "--resume" in err and "Traceback" not in err


def _resume_matches(scene_file, out, ref):
    """``--resume`` the stopped run to its end: bit-identical to the reference."""
    assert main(["run", str(scene_file), "--out", str(out), "--resume", "--no-progress",
                 "--no-png"]) == 0
    assert_identical(read(out), ref)


def test_sigkill_then_resume_is_bit_identical(reference, tmp_path):
    scene_file, ref = reference
    out = tmp_path / "run.nc"
    ckpt = ck.checkpoint_path(out)
    proc = _start(scene_file, out)
    step = _wait_for_checkpoint(proc, ckpt, min_step=200)
    time.sleep(0.3)                       # let it write frames past the checkpoint
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    # the killed output is readable up to its last complete frame, nothing lost
    part = read(out)
    n = part["time"].shape[0]
    assert n >= step // 4 + 1
    complete = np.isfinite(part["time"]) & (part["time"] < 1e30)
    done = int(np.argmin(complete)) if not complete.all() else n
    end = int(part["contact_count"][:done].sum())
    assert_identical({v: part[v][:done] if v in VARIABLES else part[v][:end]
                      for v in VARIABLES + RECORD},
                     {v: ref[v][:done] if v in VARIABLES else ref[v][:end]
                      for v in VARIABLES + RECORD})
    with np.load(ckpt) as z:
        killed_at = int(z["step"])
    _resume_matches(scene_file, out, ref)
    assert killed_at < 1200   # the run really was resumed part-way


def test_sigterm_writes_checkpoint_exits_143_and_resumes(reference, tmp_path):
    scene_file, ref = reference
    out = tmp_path / "run.nc"
    ckpt = ck.checkpoint_path(out)
    _sigterm(scene_file, out, ckpt, min_step=120)
    with np.load(ckpt) as z:
        stopped = int(z["step"])
    assert 120 <= stopped < 1200
    with netCDF4.Dataset(out) as ds:      # closed cleanly, frames up to the stop
        assert len(ds.dimensions["time"]) == stopped // 4 + 1
    _resume_matches(scene_file, out, ref)


# The same cells with a long passive relaxation (1200 steps of SBDF2, whose history
# must be restored) and a short run: a kill during relaxation must lose nothing.
RELAX_SCENE = SCENE.replace("duration = 300", "duration = 10").replace(
    "relax = 5", "relax = 300").replace('name = "resume"', 'name = "relaxresume"')


@pytest.fixture(scope="module")
def relax_reference(tmp_path_factory):
    """An uninterrupted run of RELAX_SCENE."""
    return _uninterrupted(tmp_path_factory, "relaxresume", RELAX_SCENE)


def _phase_step(path):
    with np.load(path) as z:
        return str(z["phase"]), int(z["step"])


def test_sigkill_during_relaxation_then_resume_is_bit_identical(relax_reference, tmp_path):
    """The paper relaxes for 2000 time units before its run: a SIGKILL there must leave
    a checkpoint of the relaxation, and --resume must finish the relaxation and then
    write the run exactly as an uninterrupted one (frames and per-cell series)."""
    scene_file, ref = relax_reference
    out = tmp_path / "run.nc"
    ckpt = ck.checkpoint_path(out)
    proc = _start(scene_file, out)
    _wait_for_checkpoint(proc, ckpt, min_step=200)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    phase, step = _phase_step(ckpt)
    assert phase == "relax" and 200 <= step < 1200      # killed part-way through relaxation
    assert not out.exists()                              # the run had not started
    _resume_matches(scene_file, out, ref)
    assert _phase_step(ckpt) == ("run", 40)              # the end of the run


def test_sigterm_during_relaxation_checkpoints_and_resumes(relax_reference, tmp_path):
    scene_file, ref = relax_reference
    out = tmp_path / "run.nc"
    ckpt = ck.checkpoint_path(out)
    _sigterm(scene_file, out, ckpt, min_step=120)
    phase, step = _phase_step(ckpt)
    assert phase == "relax" and 120 <= step < 1200
    _resume_matches(scene_file, out, ref)


def test_sigkill_in_a_relaxation_at_its_own_step_resumes_bit_identical(tmp_path_factory,
                                                                       tmp_path):
    """cells.relax_dt = 0.5 under the run's 0.25: the relaxation's checkpoints are
    every output.checkpoint_interval = 10 time units of its own steps (20 of them),
    and a SIGKILL there resumes to the uninterrupted run."""
    text = RELAX_SCENE.replace("relax = 300", "relax = 300\nrelax_dt = 0.5")
    scene_file, ref = _uninterrupted(tmp_path_factory, "relaxdt", text)
    out = tmp_path / "run.nc"
    ckpt = ck.checkpoint_path(out)
    proc = _start(scene_file, out)
    step = _wait_for_checkpoint(proc, ckpt, min_step=100)
    while step % 40 == 0:       # one between two of time.dt's interval (40 steps of 0.25)
        step = _wait_for_checkpoint(proc, ckpt, min_step=step + 1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    phase, step = _phase_step(ckpt)
    assert phase == "relax" and 100 <= step < 600 and step % 20 == 0
    _resume_matches(scene_file, out, ref)


def _relaxed_after_a_stop(scene, step):
    """``(sim, state)``: ``scene``'s relaxation stopped at relaxation step ``step`` (an
    observer raising there), then continued from where it stopped to time 0."""
    from conftest import StopAt, Stopped
    from spectralcells.simulation import start_relaxation

    sim = Simulation(scene)
    rel = start_relaxation(scene, sim.geometry)
    with pytest.raises(Stopped):
        initial_state(scene, sim, [StopAt(step)], relaxation=rel)
    assert rel.state.step == step
    return initial_state(scene, sim, relaxation=rel)


def test_relaxation_checkpoint_round_trip_continues_exactly():
    """In-process: relaxation interrupted at any step and continued from its saved
    state (with the run's generator after placement) gives the same time-0 state."""
    s = make_scene(RELAX_SCENE, **{"cells.relax": 10.0})
    _, whole = initial_state(s)
    _, resumed = _relaxed_after_a_stop(s, 17)
    assert np.array_equal(resumed.phih, whole.phih)
    assert np.array_equal(resumed.theta, whole.theta)
    assert np.array_equal(resumed.rng.standard_normal(4), whole.rng.standard_normal(4))


def test_a_relaxation_at_its_own_step_is_that_of_a_run_at_that_step():
    """cells.relax_dt = 0.5 under time.dt = 0.25 relaxes exactly as a scene at time.dt
    = 0.5 does (the same steps, bit for bit), and a relaxation stopped part-way
    continues to the same time-0 state; the run then steps at 0.25."""
    coarse = make_scene(RELAX_SCENE, **{"cells.relax": 10.0, "time.dt": 0.5})
    fine = make_scene(RELAX_SCENE, **{"cells.relax": 10.0, "time.dt": 0.25,
                                      "cells.relax_dt": 0.5})
    assert fine.relax_steps == coarse.relax_steps == 20
    _, want = initial_state(coarse)
    sim, got = _relaxed_after_a_stop(fine, 7)
    assert np.array_equal(got.phih, want.phih)
    assert np.array_equal(got.theta, want.theta)
    assert sim.integrator.dt == 0.25


def test_a_relaxed_state_kept_or_not_the_run_is_the_same(tmp_path):
    """A directory of relaxed states is a cache: an entry written and read back gives
    the time-0 state of the run that relaxed itself, bit for bit; a damaged entry is
    relaxed again, and a directory that cannot be written is a warning, not a stop."""
    from spectralcells import relaxed

    from spectralcells.simulation import Observer

    class Steps(Observer):
        n = 0

        def __call__(self, frame):
            Steps.n += 1

    s = make_scene(RELAX_SCENE, **{"cells.relax": 5.0})
    _, want = initial_state(s)
    d = tmp_path / "relaxed"
    for relaxes in (True, False):            # written, then read instead of relaxing
        Steps.n = 0
        _, got = initial_state(s, relax_observers=[Steps()], relaxed=d)
        assert (Steps.n >= s.relax_steps) == relaxes and (Steps.n == 0) != relaxes
        assert np.array_equal(got.phih, want.phih)
        assert np.array_equal(got.theta, want.theta)
    (entry,) = d.glob("*.npz")
    entry.write_bytes(b"not an npz")
    _, got = initial_state(s, relaxed=d)
    assert np.array_equal(got.phih, want.phih) and relaxed.load(d, s) is not None
    blocked = tmp_path / "a file"
    blocked.write_text("")
    with pytest.warns(UserWarning, match="relaxed state was not kept"):
        _, got = initial_state(s, relaxed=blocked)
    assert np.array_equal(got.phih, want.phih)


def test_finished_run_extends_with_resume_like_a_longer_run(tmp_path):
    text = SCENE.replace("duration = 300", "duration = 10").replace("scheme = \"sbdf2\"",
                                                                   "scheme = \"cnab2\"")
    f = tmp_path / "s.toml"
    f.write_text(text)
    short, longer = tmp_path / "a.nc", tmp_path / "b.nc"
    assert main(["run", str(f), "--out", str(short), "--no-progress", "--no-png"]) == 0
    assert main(["run", str(f), "--out", str(short), "--no-progress", "--no-png", "--resume",
                 "--set", "time.duration=20"]) == 0
    assert main(["run", str(f), "--out", str(longer), "--no-progress", "--no-png",
                 "--set", "time.duration=20"]) == 0
    assert_identical(read(short), read(longer))
    with netCDF4.Dataset(short) as ds:
        assert getattr(ds, "time_duration") == 20.0


def test_resume_refuses_a_different_scene_and_touches_nothing(tmp_path, capsys):
    text = SCENE.replace("duration = 300", "duration = 5")
    f = tmp_path / "s.toml"
    f.write_text(text)
    out = tmp_path / "a.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 0
    before = out.read_bytes(), ck.checkpoint_path(out).read_bytes()
    capsys.readouterr()
    assert main(["run", str(f), "--out", str(out), "--resume", "--no-progress", "--no-png",
                 "--set", "model.alpha=0.1"]) == 2
    err = capsys.readouterr().err
    assert "model.alpha" in err and len(err.strip().splitlines()) == 1
    assert main(["run", str(f), "--out", str(out), "--resume", "--force"]) == 2
    assert main(["run", str(f), "--out", str(tmp_path / "none.nc"), "--resume"]) == 2
    assert (out.read_bytes(), ck.checkpoint_path(out).read_bytes()) == before


def test_checkpoint_round_trip_and_atomic_write(tmp_path, monkeypatch):
    s = make_scene(SCENE, **{"time.duration": 2.0})
    sim, st = initial_state(s)
    st = sim.run(st, 8)
    path = tmp_path / "c.ckpt.npz"
    ck.save(path, s, st)
    back = ck.load(path).state
    assert back.step == st.step and back.time == st.time
    assert np.array_equal(back.phih, st.phih) and np.array_equal(back.theta, st.theta)
    assert len(back.history.levels) == len(st.history.levels) == 1
    lev, lev0 = back.history.levels[0], st.history.levels[0]
    assert np.array_equal(lev.uh, lev0.uh) and np.array_equal(lev.Nh, lev0.Nh)
    assert np.array_equal(lev.vx, lev0.vx)
    assert np.array_equal(back.rng.standard_normal(5), st.rng.standard_normal(5))
    good = path.read_bytes()

    def crash(fh, **arrays):   # the process dies half-way through writing
        fh.write(b"PK\x03\x04 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(ck.np, "savez", crash)
    with pytest.raises(KeyboardInterrupt):
        ck.save(path, s, st)
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    path.write_bytes(b"garbage")
    with pytest.raises(S.SceneError, match="unreadable"):
        ck.load(path)


# ---------------------------------------------------------------------------------------
# guards

MONOLAYER = """
seed = 2
[domain]
size = [54, 54]
[time]
dt = 0.5
duration = 20
output_interval = 2
[cells]
count = 58
relax = 0
[model]
alpha = 0.05
zeta = 0.02
[numerics]
planner = "estimate"
wisdom = false
"""


def test_explicit_adhesion_checkerboard_is_caught_and_good_frames_kept(tmp_path, capsys):
    """The lead's finding: explicit adhesion at dt = 0.5 grows a grid-scale
    checkerboard that the double well saturates, so phi stays in range. The
    grid-scale check stops it within the first checks; the file keeps only frames that
    passed, the checkpoint the last good state, and the CLI exits 1."""
    f = tmp_path / "m.toml"
    f.write_text(MONOLAYER + 'adhesion = "explicit"\n')
    out = tmp_path / "m.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "'grid-scale'" in err and "cell " in err and "t = " in err
    assert "numerics.adhesion = 'implicit'" in err and "time.dt" in err
    ds = read(out)
    assert 1 <= ds["time"].shape[0] < 11
    phi = ds["phi"][-1].astype(float)
    assert np.all(np.isfinite(phi)) and phi.min() > -0.5 and phi.max() < 1.5
    s = make_scene(f.read_text())
    shells = spectral_shells(Simulation(s).grid)
    assert grid_scale_ratio(np.fft.rfft2(phi), shells).max() < 1.5
    with np.load(ck.checkpoint_path(out)) as z:
        assert int(z["step"]) == 0


def test_velocity_ringing_is_caught_before_phi_leaves_its_range(tmp_path):
    """SBDF1 at dt = 1 on the paper's monolayer: the explicit coupling of the cell
    velocities rings (each cell's velocity reverses from step to step) while phi is
    still in range; the ringing check stops it at its second look (the first already
    sees it). With every check on, the spike check sees the first cell that starts to
    oscillate, earlier."""
    explicit = {"numerics.coupling": "explicit"}   # the implicit coupling holds here
    s = make_scene(MONOLAYER, **{"time.dt": 1.0, "time.duration": 60, "guards.spike": 1e9},
                   **explicit)
    with pytest.raises(SimulationDiverged) as exc:
        run_scene(s, tmp_path / "r.nc", progress=False, png=False, quiet=True)
    assert exc.value.check == "ringing" and exc.value.time == 40.0
    assert "time.dt" in str(exc.value)
    with pytest.raises(SimulationDiverged) as exc:
        run_scene(make_scene(MONOLAYER, **{"time.dt": 1.0, "time.duration": 60}, **explicit),
                  tmp_path / "s.nc", progress=False, png=False, quiet=True)
    assert exc.value.check == "spike" and exc.value.time < 40.0
    q = velocity_jitter(np.array([1.0, 1.0, 0.0]), np.zeros(3), np.array([1.0, -1.0, 0.0]),
                        np.array([0.0, 0.0, 2.0]))
    assert np.allclose(q, [0.0, 1.0, 1.0])
    # resting cells: round-off velocities have no direction and do not ring
    noise = np.array([1e-17, -2e-17]), np.array([-1e-17, 3e-17])
    assert np.all(velocity_jitter(*noise, *noise[::-1], floor=1e-9) == 0.0)


def test_resting_cells_do_not_ring(tmp_path):
    """Two passive cells far apart: their velocities are round-off and must not look
    like ringing, however often the guard looks."""
    s = make_scene(MONOLAYER, **{"cells.count": 2, "cells.init": "positions",
                                 "cells.positions": [[10.0, 10.0], [35.0, 35.0]],
                                 "cells.radii": [4.0], "model.alpha": 0.0, "model.zeta": 0.0,
                                 "guards.every": 1, "time.duration": 10})
    assert run_scene(s, tmp_path / "rest.nc", progress=False, png=False, quiet=True).step == 20


@pytest.mark.parametrize("lam", [1.5, 1.0])
def test_healthy_monolayer_passes_every_guard(lam, tmp_path):
    """Implicit adhesion, the paper's parameters, and thin interfaces (lam = h) whose
    spectrum is closest to the grid-scale threshold: no guard may fire."""
    s = make_scene(MONOLAYER, **{"model.lam": lam, "guards.every": 2})
    state = run_scene(s, tmp_path / "ok.nc", progress=False, png=False, quiet=True)
    assert state.step == s.steps


@pytest.fixture(scope="module")
def healthy():
    s = make_scene(MONOLAYER, **{"cells.relax": 10})
    sim, st = initial_state(s)
    return sim, st, sim.grid.irfft2(st.phih)


def _frame(healthy, edit=None):
    """A frame of ``edit(phi)`` at t = 12.5 (rates evaluated now: the solver reuses the
    buffer of ``phi`` at its next evaluation)."""
    sim, st, phi = healthy
    if edit is None:
        return Frame(st, sim.evaluate(st), sim)
    phi = phi.copy()
    edit(phi)
    st2 = sim.state_from_fields(phi, st.theta, st.rng, time=12.5, step=25)
    return Frame(st2, sim.evaluate(st2), sim)


def _edit_finite(phi):
    phi[5, 3, 4] = np.nan


def _edit_range(phi):
    phi[7] *= 1.4


def _edit_leak(phi):
    phi[11] = 0.3


def _edit_area(phi):      # cell 2 swells to a disc of radius 1.4 R: ~40 % too large
    from spectralcells.grid import Grid
    from spectralcells.initial import disc_fields
    g = Grid((54.0, 54.0), 1.0, planner="estimate", wisdom=False)
    phi[2] = disc_fields(g, [(20.0, 30.0)], 1.4 * 4.0, 1.5)[0]


@pytest.mark.parametrize("edit,check,cell", [(_edit_finite, "finite", 5), (_edit_range, "range", 7),
                                             (_edit_leak, "leak", 11), (_edit_area, "area", 2)])
def test_each_guard_names_check_cell_time_and_remedy(healthy, edit, check, cell):
    guard = DivergenceGuard.from_scene(healthy[0].scene)
    guard.check(_frame(healthy))           # the healthy frame passes (and arms the area check)
    bad = _frame(healthy, edit)
    with pytest.raises(SimulationDiverged) as exc:
        guard.check(bad)
    e = exc.value
    assert (e.check, e.cell, e.time) == (check, cell, 12.5)
    msg = str(e)
    assert f"'{check}'" in msg and f"cell {cell}" in msg and "t = 12.5" in msg
    assert "time.dt" in msg and "\n" not in msg


def _squeeze(healthy, r, s):
    """Cell 7 as a small disc of radius ``r R`` at its centre, ``phi`` lifted to ``s``."""
    from spectralcells.initial import disc_fields
    sim, st, _ = healthy
    x, y = sim.centres(st)

    def edit(phi):
        phi[7] = s * disc_fields(sim.grid, [(x[7], y[7])], r * 4.0, 1.5)[0]
    return edit


def test_the_range_check_allows_a_squeezed_cell_its_bulk_value(healthy):
    """A cell squeezed to about half its area holds phi near 1.5 in its bulk (the area
    constraint, :func:`spectralcells.terms.bulk_value`): the range check's bound rises
    with it, so the state passes (the runs of the rigid zeta = 0.06 line); a cell far
    above its bulk value still fails, and the message says it is squeezed."""
    from spectralcells import terms
    sim = healthy[0]
    m = sim.scene.model
    guard = DivergenceGuard.from_scene(sim.scene)
    guard.check(_frame(healthy))
    squeezed = _frame(healthy, _squeeze(healthy, 0.5, 1.72))
    area = squeezed.rates.area[7]
    bulk = terms.bulk_value(m.gamma, m.lam, m.mu, 4.0, area)
    peak = squeezed.phi[7].max()
    assert area / (np.pi * 16) < 0.55 and peak > 1.5 and abs(peak - bulk) < 0.12
    guard.check(squeezed)                      # passes: phi at its bulk value
    guard = DivergenceGuard.from_scene(sim.scene)   # (a guard checks a step once)
    guard.check(_frame(healthy))
    with pytest.raises(SimulationDiverged) as exc:
        guard.check(_frame(healthy, _squeeze(healthy, 0.4, 2.6)))
    e = exc.value
    assert (e.check, e.cell) == ("range", 7)
    assert re.search(r"bulk value to 1\.\d+ of a cell squeezed to 0\.\d\d pi R\^2", str(e))


def test_guard_measures_on_healthy_fields(healthy):
    sim, st, phi = healthy
    assert leak_fraction(phi).max() < 0.2
    shells = spectral_shells(sim.grid)
    assert grid_scale_ratio(st.phih, shells).max() < 1.0
    # a small checkerboard added to one cell is a spectrum rising to the grid scale
    X, Y = sim.grid.meshgrid()
    k = 2 * np.pi * 26 / 54
    bad = _frame(healthy, lambda p: p.__setitem__(4, p[4] + 0.05 * np.cos(k * X) * np.cos(k * Y)))
    r = grid_scale_ratio(bad.state.phih, shells)
    assert int(np.argmax(r)) == 4 and r[4] > 10


# ---------------------------------------------------------------------------------------
# the per-cell spike check

def _spike_frame(healthy, vx, vy, step=25, time=12.5):
    sim, st, _ = healthy
    rates = type("R", (), {"vcx": np.asarray(vx, float), "vcy": np.asarray(vy, float)})()
    state = type("St", (), {"step": step, "time": time})()
    return type("F", (), {"rates": rates, "sim": sim, "step": step, "time": time,
                          "state": state})()


def _look(guard, healthy, prev, now):
    guard.prev = (24, np.asarray(prev[0], float), np.asarray(prev[1], float))
    guard.check_spike(_spike_frame(healthy, *now))


def test_spike_check_fires_on_one_cell_and_names_it(healthy):
    """58 cells moving at ~0.1 in random directions; cell 7 reverses at 2.5 (a change
    of 25 times the median speed, allowed 15): the check names the check, the cell, the time and the remedy."""
    rng = np.random.default_rng(0)
    n = healthy[0].n
    ang = rng.uniform(-np.pi, np.pi, n)
    speed = rng.uniform(0.05, 0.15, n)
    vx, vy = speed * np.cos(ang), speed * np.sin(ang)
    now_x, now_y = vx.copy(), vy.copy()
    now_x[7], now_y[7] = -2.5 * np.cos(ang[7]), -2.5 * np.sin(ang[7])
    q = velocity_spike(now_x, now_y, vx, vy)
    assert int(np.argmax(q)) == 7 and q[7] > 20 and np.delete(q, 7).max() == 0.0
    guard = DivergenceGuard.from_scene(healthy[0].scene)
    with pytest.raises(SimulationDiverged) as exc:
        _look(guard, healthy, (vx, vy), (now_x, now_y))
    e = exc.value
    assert (e.check, e.cell, e.time) == ("spike", 7, 12.5)
    msg = str(e)
    assert "'spike'" in msg and "cell 7" in msg and "t = 12.5" in msg
    assert "time.dt" in msg and "\n" not in msg
    # the threshold is the scene's guards.spike
    lax = make_scene(MONOLAYER, **{"guards.spike": 50.0})
    _look(DivergenceGuard.from_scene(lax), healthy, (vx, vy), (now_x, now_y))  # 25 < 50


def test_spike_check_quiet_on_uniform_and_resting_layers(healthy):
    guard = DivergenceGuard.from_scene(healthy[0].scene)
    n = healthy[0].n
    # every cell at the same velocity, turning slowly: nothing stands out
    v = np.full(n, 0.1)
    _look(guard, healthy, (v, 0 * v), (0.99 * v, 0.14 * v))
    # the whole layer reversing is the ringing check's business (ratio 2 here)
    assert velocity_spike(-v, 0 * v, v, 0 * v).max() == pytest.approx(2.0)
    _look(guard, healthy, (v, 0 * v), (-v, 0 * v))
    # a layer at rest: round-off velocities, median ~1e-16, one cell ten times noisier.
    # Measured against the median they would be a 'spike'; the floor 0.01 lam/dt
    # (a cell moving 1 % of the interface width per step) keeps them quiet.
    rng = np.random.default_rng(1)
    prev = rng.normal(0, 1e-16, (2, n))
    now = rng.normal(0, 1e-16, (2, n))
    now[:, 3] *= 1e3
    assert velocity_spike(now[0], now[1], prev[0], prev[1]).max() > 100
    _look(guard, healthy, prev, now)
    # passive relaxation: slow cells (median 0.004), one moving 0.04
    prev = np.full((2, n), 0.004)
    now = prev.copy()
    now[:, 5] = 0.04
    _look(guard, healthy, prev, now)


def test_single_cell_spike_at_too_large_dt_stops_the_run():
    """The paper's parameters on the quarter box (58 cells), relaxed for 100 time units:
    at dt = 0.5 one cell starts to oscillate at t = 132 (its velocity change reaches
    44 times the median speed a few steps later) while the median-based ringing check
    sees nothing; the spike check stops the run there. At dt = 0.25 the same stretch
    runs through. (Explicit velocity coupling: the implicit one is spike-free at 0.5.)"""
    base = {"domain.size": [54, 54], "cells.count": 58, "cells.relax": 100.0,
            "output.fields": False, "numerics.coupling": "explicit"}
    paper = Path(__file__).parents[1] / "runs" / "paper.toml"
    s = make_scene(paper.read_text(), **base, **{"time.dt": 0.5, "time.duration": 200.0})
    sim, st = initial_state(s)
    with pytest.raises(SimulationDiverged) as exc:
        sim.run(st, s.steps, [DivergenceGuard.from_scene(s)])
    assert exc.value.check == "spike" and 100.0 < exc.value.time < 200.0
    assert "time.dt than 0.5" in str(exc.value)
    assert "numerics.coupling = 'implicit'" in str(exc.value)
    t_fail = exc.value.time
    s2 = make_scene(paper.read_text(), **base, **{"time.dt": 0.25,
                                                   "time.duration": t_fail + 20.0})
    sim2, st2 = initial_state(s2)
    assert sim2.run(st2, s2.steps, [DivergenceGuard.from_scene(s2)]).step == s2.steps


@pytest.mark.filterwarnings("ignore::RuntimeWarning")     # the blow-up's NaN
def test_a_local_blow_up_names_the_displacement_limit_and_the_limit_holds_it():
    """One cell of the local formulation driven at ``alpha = 2`` (pointwise speeds near
    2) at ``dt = 0.5``: a step-dependent check stops it within a few time units, and
    its remedy names ``time.max_displacement`` first; with ``time.max_displacement = 0.4`` the same
    scene runs through the guards."""
    from conftest import local_cells_scene

    over = {"model.zeta": 0.0, "model.alpha": 2.0, "model.xi": 1.0,
            "model.polarity.D_pol": 0.0, "time.duration": 20.0}
    s = local_cells_scene(1, **over)
    sim, st = initial_state(s)
    with pytest.raises(SimulationDiverged) as exc:
        sim.run(st, s.steps, [DivergenceGuard.from_scene(s)])
    msg = str(exc.value)
    assert exc.value.time <= 10
    assert "set time.max_displacement = 0.4" in msg and "time.dt than 0.5" in msg
    s2 = local_cells_scene(1, **over, **{"time.max_displacement": 0.4})
    sim2, st2 = initial_state(s2)
    assert sim2.run(st2, s2.steps, [DivergenceGuard.from_scene(s2)]).step == s2.steps
    assert sim2.substeps["largest"] >= 3


# ---------------------------------------------------------------------------------------
# guard messages that are true

def _edit_squeeze(phi):   # cell 2 shrinks to a disc of radius 0.4 R: 84 % too small
    from spectralcells.grid import Grid
    from spectralcells.initial import disc_fields
    g = Grid((54.0, 54.0), 1.0, planner="estimate", wisdom=False)
    phi[2] = disc_fields(g, [(20.0, 30.0)], 0.4 * 4.0, 1.5)[0]


@pytest.mark.parametrize("edit,dt_advice,says", [
    (_edit_finite, True, "the time step is too large"),
    (_edit_range, False, "numerical blow-up or an unresolved interface"),
    (_edit_leak, False, "dissolved into the background"),
    (_edit_area, False, "no physical cause"),
    (_edit_squeeze, False, "squeezed by its neighbours, which can be physical"),
])
def test_only_dt_dependent_checks_advise_a_smaller_dt(healthy, edit, dt_advice, says):
    """NaN, the spectrum, ringing and spikes are known to go with the step; a squeezed
    cell can be physical (strong activity: dt = 0.125 and 0.5 squeeze alike), so the
    area check must not promise that a smaller time.dt helps."""
    guard = DivergenceGuard.from_scene(healthy[0].scene)
    guard.check(_frame(healthy))
    with pytest.raises(SimulationDiverged) as exc:
        guard.check(_frame(healthy, edit))
    msg = str(exc.value)
    assert says in msg and "\n" not in msg
    assert ("try a smaller time.dt" in msg) == dt_advice, msg
    if exc.value.check in ("range", "leak"):
        assert "half the domain.spacing (0.5) an unresolved interface" in msg
    if exc.value.check == "area" and "squeezed" in msg:
        assert "lower guards.area_min (now 0.2)" in msg and "half the time.dt" in msg


def test_failure_during_relaxation_names_the_relaxation_and_its_time(tmp_path, capsys):
    """Explicit adhesion at dt = 0.5 breaks during a relaxation of 10 steps, shorter
    than guards.every = 20: the guard checks the relaxation's last frame, so the
    message names the relaxation and its time (it said "at t = 0 (run, step 0)"),
    and no output is left behind."""
    f = tmp_path / "m.toml"
    f.write_text(MONOLAYER.replace("relax = 0", "relax = 5") + 'adhesion = "explicit"\n')
    out = tmp_path / "m.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert ("at relaxation time 5 of cells.relax = 5 (relaxation step 10, before the run's "
            "t = 0)") in err
    assert "(run, step 0)" not in err and "the run had not started" in err
    assert not out.exists()


def test_a_failure_at_the_relaxations_own_step_names_cells_relax_dt(tmp_path, capsys):
    """The relaxation of the test above at cells.relax_dt = 0.5 under a stable time.dt
    = 0.1: its step-dependent advice is for the relaxation's step, by its key."""
    f = tmp_path / "m.toml"
    f.write_text(MONOLAYER.replace("dt = 0.5", "dt = 0.1")
                 .replace("relax = 0", "relax = 5\nrelax_dt = 0.5") + 'adhesion = "explicit"\n')
    out = tmp_path / "m.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "at relaxation time 5 of cells.relax = 5 (relaxation step 10," in err
    assert "cells.relax_dt than 0.5" in err and "time.dt" not in err, err


def test_guard_rejecting_the_first_frame_leaves_no_empty_output(tmp_path, capsys):
    f = tmp_path / "m.toml"
    f.write_text(MONOLAYER + 'adhesion = "explicit"\n')
    out = tmp_path / "m.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png",
                 "--set", "guards.grid_scale=1e-9"]) == 1
    err = capsys.readouterr().err
    assert "at t = 0 (run, step 0)" in err and "no frame passed the guards" in err
    assert not out.exists()
