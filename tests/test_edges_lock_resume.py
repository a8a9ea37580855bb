"""One writer per output (a second run is refused, with or without --force, and
touches nothing) and a resume that continues the run that was started (the hint
printed after a signal works verbatim, --set values included)."""
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import netCDF4
import numpy as np
import pytest

from spectralcells import checkpoint as ck
from spectralcells import scene as S
from spectralcells.cli import main
from spectralcells.outputlock import OutputBusy, OutputLock, lock_path
from spectralcells.runner import run_scene

ROOT = Path(__file__).parents[1]
BIN = Path(sys.executable).parent

# 8 cells, SBDF2: small enough to run in seconds, with a history that a resume must
# restore. The file says duration 100 and relax 5; the runs below override both.
SCENE = """
name = "lock"
seed = 3
[domain]
size = [32, 32]
[time]
dt = 0.25
duration = 100
scheme = "sbdf2"
output_interval = 1
[cells]
count = 8
relax = 5
[numerics]
planner = "estimate"
wisdom = false
[output]
checkpoint_interval = 5
"""
SETS = ["--set", "time.duration=1000", "--set", "cells.relax=10"]
VARIABLES = ("phi", "time", "com_x", "vel_x", "theta", "area", "free_energy")


def _env():
    # the console script of this environment first on PATH: hints are run verbatim
    return dict(os.environ, PYTHONPATH=str(ROOT), PATH=f"{BIN}{os.pathsep}{os.environ['PATH']}")


def _read(path):
    with netCDF4.Dataset(path) as ds:
        return {v: np.ma.filled(ds[v][:], np.nan) for v in VARIABLES}


def _cli(args, capsys):
    rc = main(args)
    return rc, capsys.readouterr().err


def _wait(pred, proc, timeout=90.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail(f"run ended early: {proc.stderr.read()}")
        if pred():
            return
        time.sleep(0.05)
    proc.kill()
    pytest.fail("timed out")


def _ckpt_step(path):
    try:
        with np.load(path) as z:
            return int(z["step"]), str(z["phase"])
    except (OSError, ValueError, KeyError):
        return -1, ""


def test_second_run_is_refused_while_the_first_writes_and_the_hint_resumes_it(tmp_path, capsys):
    """Process A runs with two --set values. While it writes: a second process with
    --force and another seed, and this process with and without --force and with
    --resume, each exit 2 with the one line naming A's pid. SIGTERM then stops A, and
    the "continue with:" command it prints, run verbatim in a shell, finishes the run
    bit-identical to an uninterrupted one with the same --set values."""
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    out = tmp_path / "out" / "x.nc"
    a = subprocess.Popen([sys.executable, "-m", "spectralcells", "run", str(scene), "--out",
                          str(out), "--no-progress", "--no-png", *SETS], cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    ckpt = ck.checkpoint_path(out)
    _wait(lambda: _ckpt_step(ckpt)[1] == "run" and _ckpt_step(ckpt)[0] >= 20, a)
    busy = f"spectralcells: error: {out} is being written by another run (pid {a.pid})"

    b = subprocess.run([sys.executable, "-m", "spectralcells", "run", str(scene), "--out",
                        str(out), "--force", "--set", "seed=2", "--no-progress"],
                       capture_output=True, text=True, env=_env(), timeout=120)
    assert (b.returncode, b.stderr.strip()) == (2, busy), b.stderr
    for extra in ([], ["--force"], ["--resume"]):
        rc, err = _cli(["run", str(scene), "--out", str(out), "--no-progress", *extra], capsys)
        assert (rc, err.strip()) == (2, busy), extra
    assert a.poll() is None, "the first run must still be running"

    a.send_signal(signal.SIGTERM)
    _, err = a.communicate(timeout=60)
    assert a.returncode == 143, err
    assert not lock_path(out).exists()                     # released on the way out
    hint = err.strip().split("continue with: ", 1)[1]
    assert hint == shlex.join(["spectralcells", "run", str(scene), "--resume", "--out",
                               str(out)])                 # no --set needed
    r = subprocess.run(hint + " --no-progress --no-png", shell=True, cwd=tmp_path,
                       capture_output=True, text=True, env=_env(), timeout=300)
    assert r.returncode == 0, r.stderr

    ref = tmp_path / "ref.nc"
    run_scene(S.load(scene, SETS[1::2]), ref, progress=False, png=False, quiet=True)
    got, want = _read(out), _read(ref)
    assert want["time"][-1] == 1000.0
    for v in VARIABLES:
        assert np.array_equal(got[v], want[v], equal_nan=True), v
    with netCDF4.Dataset(out) as ds:
        lines = ds.history.splitlines()
    assert len(lines) == 2 and "--set time.duration=1000" in lines[0] and "--resume" in lines[1]


@pytest.fixture
def finished(tmp_path):
    """A finished short run ``(scene file, output)``."""
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE.replace("duration = 100", "duration = 5"))
    out = tmp_path / "x.nc"
    assert main(["run", str(scene), "--out", str(out), "--no-progress", "--no-png"]) == 0
    return scene, out


def _files(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_busy_output_is_not_touched_with_or_without_force(finished, capsys):
    scene, out = finished
    capsys.readouterr()
    before = _files(out.parent)
    holder = OutputLock(out).acquire()
    try:
        held = _files(out.parent)
        for extra in ([], ["--force"], ["--resume"], ["--force", "--set", "seed=2"]):
            rc, err = _cli(["run", str(scene), "--out", str(out), "--no-progress", *extra],
                           capsys)
            assert rc == 2 and err == (f"spectralcells: error: {out} is being written by "
                                       f"another run (pid {os.getpid()})\n"), err
        assert _files(out.parent) == held
    finally:
        holder.release()
    assert _files(out.parent) == before          # lock and pid files gone


def test_stale_lock_of_a_dead_process_is_named_and_taken_over(finished, capsys):
    """A SIGKILLed run leaves its lock file and pid: the kernel has dropped the lock,
    so the next run proceeds and says whose lock it found."""
    scene, out = finished
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock_path(out).write_text("")
    Path(str(lock_path(out)) + ".pid").write_text(f"{dead.pid}\n")
    capsys.readouterr()
    rc, err = _cli(["run", str(scene), "--out", str(out), "--no-progress", "--no-png",
                    "--resume", "--set", "time.duration=6"], capsys)
    assert rc == 0, err
    assert f"last locked by pid {dead.pid}, which is no longer running" in err
    assert not lock_path(out).exists()


def test_output_lock_is_exclusive_between_lock_objects(tmp_path):
    out = tmp_path / "deep" / "er" / "x.nc"
    with OutputLock(out):
        assert lock_path(out).exists()
        with pytest.raises(OutputBusy, match=r"is being written by another run \(pid \d+\)"):
            OutputLock(out).acquire()
    assert not (tmp_path / "deep").exists()      # the folders it made, nothing in them


def test_second_sweep_on_one_directory_is_refused(tmp_path, capsys):
    sweep = tmp_path / "sw.toml"
    (tmp_path / "base.toml").write_text(SCENE.replace("duration = 100", "duration = 1"))
    sweep.write_text('name = "sw"\nscene = "base.toml"\nout = "runs"\n'
                     '[grid]\n"model.alpha" = [0.0, 0.1]\n')
    with OutputLock(tmp_path / "runs" / "observables.nc"):
        rc, err = _cli(["sweep", str(sweep), "--out", str(tmp_path / "runs")], capsys)
    assert rc == 2 and err.strip() == (f"spectralcells: error: {tmp_path / 'runs' / 'observables.nc'}"
                                       f" is being written by another run (pid {os.getpid()})")
    assert not any(p.suffix == ".nc" for p in (tmp_path / "runs").glob("*"))


def test_sweep_point_being_written_elsewhere_raises_busy(tmp_path):
    from spectralcells.sweep import run_point

    import pickle

    path = tmp_path / "alpha=0.nc"
    with OutputLock(path):
        with pytest.raises(OutputBusy) as exc:
            run_point(SCENE, {"time.duration": 1.0}, str(path), None, {})
    assert not path.exists()
    back = pickle.loads(pickle.dumps(exc.value))   # as from a Dask worker
    assert str(back) == str(exc.value) and back.pid == os.getpid()


def test_resume_takes_the_stored_overrides_and_refuses_contradictions(tmp_path, capsys):
    """Started with --set cells.relax=10 --set time.duration=5: --resume without them
    continues that run (extending it with a new duration works); a --set or a scene
    file that contradicts the stored scene exits 2 naming the key, output untouched."""
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    out = tmp_path / "x.nc"
    assert main(["run", str(scene), "--out", str(out), "--no-progress", "--no-png",
                 "--set", "cells.relax=10", "--set", "time.duration=5"]) == 0
    capsys.readouterr()
    before = _files(tmp_path)
    rc, err = _cli(["run", str(scene), "--out", str(out), "--resume", "--no-progress",
                    "--set", "cells.relax=20"], capsys)
    assert rc == 2 and "cells.relax = 20.0 differs" in err and len(err.splitlines()) == 1
    scene.write_text(SCENE.replace("count = 8", "count = 9"))
    rc, err = _cli(["run", str(scene), "--out", str(out), "--resume", "--no-progress"], capsys)
    assert rc == 2 and "cells.count = 9 differs" in err
    assert _files(tmp_path) == {**before, "s.toml": scene.read_bytes()}
    scene.write_text(SCENE)
    rc, err = _cli(["run", str(scene), "--out", str(out), "--resume", "--no-progress",
                    "--no-png", "--set", "time.duration=8"], capsys)
    assert rc == 0, err
    with netCDF4.Dataset(out) as ds:
        assert ds.time_duration == 8.0 and ds.cells_relax == 10.0
        assert float(ds["time"][-1]) == 8.0
