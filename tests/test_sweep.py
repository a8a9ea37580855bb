"""A two-point sweep on a local Dask cluster: runs, restart, combined dataset, figures."""
import numpy as np
import pytest
import xarray as xr

pytest.importorskip("dask.distributed")

from spectralcells import sweep as sweep_mod  # noqa: E402
from spectralcells.scene import SceneError  # noqa: E402

SWEEP = """
name = "two"
t_min = 4
[set]
"domain.size" = [24, 24]
"cells.count" = 8
"cells.relax" = 4
"time.dt" = 0.5
"time.duration" = 12
"time.output_interval" = 2
"numerics.planner" = "estimate"
"numerics.wisdom" = false
"model.polarity.mode" = "velocity"
[grid]
"model.alpha" = [0.0, 0.08]
"model.zeta" = [0.0]
[reduced]
set = {"time.duration" = 8}
[[plot]]
kind = "phase"
x = "model.alpha"
y = "model.zeta"
name = "phase"
[[plot]]
kind = "curve"
x = "model.alpha"
y = ["speed", "vicsek"]
name = "curves"
"""


@pytest.fixture
def sweep_file(tmp_path):
    p = tmp_path / "two.toml"
    p.write_text(SWEEP)
    return p


def test_two_point_sweep_on_a_local_cluster_and_restart(sweep_file, tmp_path):
    from dask.distributed import LocalCluster

    out = tmp_path / "runs"
    sw = sweep_mod.load(sweep_file, out=str(out))
    assert [p["model.alpha"] for p in sw.points()] == [0.0, 0.08]
    logs = []
    # first pass on a running scheduler (in-process workers), as --scheduler ADDRESS does
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        ds = sweep_mod.run(sw, scheduler=cluster.scheduler_address, log=logs.append)
    assert sum("ran" in m for m in logs) == 2
    assert set(ds.dims) == {"alpha", "zeta"} and ds.alpha.attrs["scene_key"] == "model.alpha"
    assert (out / "alpha=0_zeta=0.nc").exists() and (out / "alpha=0.08_zeta=0.nc").exists()
    assert (out / "phase.png").stat().st_size > 0 and (out / "curves.png").stat().st_size > 0
    v = ds.speed.sel(zeta=0.0).values
    assert v[1] > v[0] and v[1] == pytest.approx(0.08, rel=0.3)   # free cells move at alpha/xi
    on_disk = xr.open_dataset(out / "observables.nc")
    np.testing.assert_allclose(on_disk.speed.values, ds.speed.values)
    assert set(np.unique(on_disk.state.values)) <= {0, 1, 2}
    on_disk.close()

    import csv
    with open(out / "two.csv", newline="") as fh:
        first = list(csv.DictReader(fh))

    # an interrupted run leaves only a .part file: the restart reruns just that one,
    # on the default LocalCluster (worker processes)
    (out / "alpha=0.08_zeta=0.nc").rename(out / "alpha=0.08_zeta=0.part.nc")
    logs.clear()
    ds2 = sweep_mod.run(sw, workers=1, log=logs.append, plots=False)
    statuses = sorted(m.split(": ")[1].split()[0] for m in logs if m.startswith("["))
    assert statuses == ["done", "ran"]
    assert not (out / "alpha=0.08_zeta=0.part.nc").exists()
    np.testing.assert_allclose(ds2.speed.values, ds.speed.values, rtol=1e-10)

    # the results table: one row per run with the scene keys, the formulation and the
    # observables; on a machine without the run files the sweep takes its rows and
    # runs nothing
    with open(out / "two.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["model.alpha"]) for r in rows] == [0.0, 0.08]
    # the run found complete keeps the compute and status of the pass that ran it
    assert (rows[0]["status"], rows[0]["wall"]) == ("ran", first[0]["wall"])
    assert float(first[0]["wall"]) > 0 and rows[1]["status"] == "ran"
    assert {"model.velocity", "seed", "cells", "duration", "t_min", "rearrangement_rate",
            "deformation", "speed", "vicsek", "state"} <= set(rows[0])
    assert float(rows[1]["speed"]) == pytest.approx(float(ds.speed.sel(zeta=0.0)[1]), rel=1e-5)
    for f in out.glob("alpha=*.nc"):
        f.unlink()
    logs.clear()
    ds3 = sweep_mod.run(sw, workers=1, log=logs.append, plots=False)
    assert sum(m.startswith("[recorded]") for m in logs) == 2
    assert not any("ran" in m for m in logs)
    np.testing.assert_allclose(ds3.speed.values, ds.speed.values, rtol=1e-5)
    # a pass that runs one point again rewrites the table: the row it took from the
    # table keeps the status and compute of the pass that ran it, not "recorded"
    with open(out / "two.csv", newline="") as fh:
        header = fh.readline()
    (out / "two.csv").write_text(header + ",".join(rows[0][k] for k in rows[0]) + "\n")
    sweep_mod.run(sw, workers=1, log=lambda m: None, plots=False)
    with open(out / "two.csv", newline="") as fh:
        again = list(csv.DictReader(fh))
    assert (again[0]["status"], again[0]["wall"]) == ("ran", rows[0]["wall"])
    assert again[1]["status"] == "ran"


def test_sweep_file_errors_name_the_problem(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(SWEEP.replace('"model.zeta" = [0.0]', '"model.zeta" = 0.0'))
    with pytest.raises(SceneError, match="model.zeta.*non-empty list"):
        sweep_mod.load(p)
    p.write_text(SWEEP.replace('"model.alpha" = [0.0, 0.08]', '"model.alfa" = [0.0, 0.08]')
                 .replace('x = "model.alpha"', 'x = "model.alfa"'))
    with pytest.raises(SceneError, match="alfa"):
        sweep_mod.load(p)
    p.write_text(SWEEP)
    red = sweep_mod.load(p, reduced=True)
    assert red.set["time.duration"] == 8 and red.name == "two_reduced"


def test_shipped_sweep_files_are_valid():
    from pathlib import Path

    files = sorted((Path(__file__).parents[1] / "runs" / "sweeps").glob("*.toml"))
    assert files
    for f in files:
        for reduced in (False, True):
            sw = sweep_mod.load(f, reduced=reduced)
            # a one-point check (a single large box) has nothing to draw against
            assert sw.points() and (sw.plots or len(sw.points()) == 1), f


def test_results_table_keeps_every_row_while_a_sweep_runs(sweep_file, tmp_path):
    """The table is rewritten as each run finishes: rows of points not finished yet in
    this pass, and rows of points no longer in the grid, stay as they were."""
    import csv

    sw = sweep_mod.load(sweep_file, out=str(tmp_path / "runs"))
    path = tmp_path / "table.csv"
    old = [{"model.alpha": "0.08", "model.zeta": "0", "speed": "0.07", "state": "liquid"},
           {"model.alpha": "0.5", "model.zeta": "0", "speed": "0.4", "state": "liquid"},
           {"model.alpha": "0", "model.zeta": "0", "speed": "9", "state": "jammed"}]
    first = {0: {"speed": 0.001, "state": "jammed", "status": "ran", "wall": 1.0}}
    sweep_mod.write_csv(sw, first, path, kept=old)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    # point 0 from this pass, point 1 as it was, the row of no point last
    assert [(r["model.alpha"], r["speed"]) for r in rows] == [
        ("0", "0.001"), ("0.08", "0.07"), ("0.5", "0.4")]
    assert sweep_mod.committed_rows(sw, rows)[1]["speed"] == "0.07"


def test_a_failed_run_keeps_its_frames_and_state_where_its_note_says(tmp_path):
    """A run a guard stops keeps its good frames and its last checkpoint under
    ``.failed`` names, and its note names those files (not the removed ``.part`` ones)."""
    text = SWEEP.split("[grid]")[0].replace('"time.duration" = 12', '"time.duration" = 40') \
        + '"numerics.coupling" = "explicit"\n"output.checkpoint_interval" = 2\n' \
        + '[grid]\n"model.zeta" = [2.0]\n'
    (tmp_path / "f.toml").write_text(text)
    sw = sweep_mod.load(tmp_path / "f.toml", out=str(tmp_path / "runs"))
    pt = sw.points()[0]
    res = sweep_mod._run_point(sw.base_toml, {**sw.set, **pt}, str(sw.run_path(pt)),
                               sw.t_min, {})
    assert res["status"] == "failed" and "ringing" in res["message"]
    names = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert names == ["zeta=2.failed", "zeta=2.failed.ckpt.npz", "zeta=2.failed.nc"]
    note = (tmp_path / "runs" / "zeta=2.failed").read_text()
    assert ".part" not in note and "zeta=2.failed.nc" in note and "failed.ckpt.npz" in note


WHERE = SWEEP.replace("[reduced]", """[[where]]
match = {"model.alpha" = [0.08]}
set = {"time.dt" = 0.25, "time.scheme" = "sbdf2"}
[reduced]""")


def test_where_shows_in_the_dry_run_listing(tmp_path, capsys):
    from spectralcells.cli import main

    p = tmp_path / "where.toml"
    p.write_text(WHERE)
    assert main(["sweep", str(p), "--dry-run", "--out", str(tmp_path / "out")]) == 0
    still, moved = [line for line in capsys.readouterr().out.splitlines()
                    if line.startswith("to do")]
    assert "alpha=0_" in still and "(" not in still
    assert "alpha=0.08_" in moved and "time.dt = 0.25" in moved and "'sbdf2'" in moved


def test_the_dry_run_says_where_an_interrupted_run_resumes(sweep_file, tmp_path, capsys):
    """A run stopped in its relaxation and one stopped in its run (their checkpoints'
    phase and time) are listed with the time each resumes at; a checkpoint written with
    other settings (a [[where]] added since) is listed as what the sweep does with it,
    the run started again, naming the setting."""
    from spectralcells.checkpoint import checkpoint_path
    from spectralcells import scene as scene_mod
    from spectralcells.cli import main

    out = tmp_path / "out"
    sw = sweep_mod.load(sweep_file, out=str(out))
    out.mkdir()

    def stopped(first_phase, first_time, **change):
        """Checkpoints of both runs, the first at ``first_phase, first_time`` and
        written with ``change`` on top of its settings; the dry run's to-do lines."""
        for k, point in enumerate(sw.points()):
            scene = scene_mod.loads(sw.base_toml, {**sw.overrides(point),
                                                   **(change if k == 0 else {})})
            path = sw.run_path(point)
            np.savez(checkpoint_path(path.with_name(path.stem + ".part.nc")),
                     phase=first_phase if k == 0 else "run",
                     time=first_time if k == 0 else 6.0,
                     scene_toml=np.array(scene_mod.to_toml(scene)))
        assert main(["sweep", str(sweep_file), "--dry-run", "--out", str(out)]) == 0
        return [line for line in capsys.readouterr().out.splitlines()
                if line.startswith("to do")]

    first, second = stopped("relax", 2.5)
    assert first.endswith("[resumes its relaxation at 2.5 of 4]"), first
    assert second.endswith("[resumes at t = 6 of 12]"), second
    first, _ = stopped("run", 6.0, **{"time.dt": 0.125})
    assert first.endswith("[a checkpoint with time.dt = 0.125, not 0.5: the run starts again]")
    # what may change on resume does not start the run again
    first, _ = stopped("run", 6.0, **{"time.duration": 10.0})
    assert first.endswith("[resumes at t = 6 of 12]"), first


def test_where_sets_the_matching_runs_only_and_the_table_says_so(tmp_path):
    """A [[where]] changes the runs whose grid values it matches and no other; the
    results table gets a column for what it sets, run by run."""
    p = tmp_path / "where.toml"
    p.write_text(WHERE)
    sw = sweep_mod.load(p)
    still, moved = sw.points()
    assert still["model.alpha"] == 0.0 and moved["model.alpha"] == 0.08
    assert (sw.scene(still).time.dt, sw.scene(still).time.scheme) == (0.5, "sbdf1")
    assert (sw.scene(moved).time.dt, sw.scene(moved).time.scheme) == (0.25, "sbdf2")
    assert sw.overrides(moved)["time.dt"] == 0.25 and sw.overrides(still)["time.dt"] == 0.5
    rows = sweep_mod.csv_rows(sw, {0: {"state": "jammed"}, 1: {"state": "liquid"}})
    assert [r["time.dt"] for r in rows] == [0.5, 0.25]
    assert [r["time.scheme"] for r in rows] == ["sbdf1", "sbdf2"]
    plain = tmp_path / "two.toml"
    plain.write_text(SWEEP)
    assert sweep_mod.load(plain).where_keys == [] and "time.dt" not in \
        sweep_mod.csv_rows(sweep_mod.load(plain), {0: {"state": "jammed"}})[0]


@pytest.mark.parametrize("clause, message", [
    ('match = {"model.omega" = [0.1]}\nset = {"time.dt" = 0.25}', "not a grid key"),
    ('match = {"model.alpha" = [0.05]}\nset = {"time.dt" = 0.25}', r"\[0.05\] is not in"),
    ('match = {"model.alpha" = [0.08]}\nset = {"model.zeta" = 0.1}', "set by the grid"),
    ('match = {"model.alpha" = [0.08]}', "exactly a non-empty match"),
])
def test_where_errors_name_the_problem(tmp_path, clause, message):
    p = tmp_path / "bad.toml"
    p.write_text(SWEEP.replace("[reduced]", f"[[where]]\n{clause}\n[reduced]"))
    with pytest.raises(SceneError, match=message):
        sweep_mod.load(p)


def test_a_where_added_later_does_not_relabel_recorded_runs(tmp_path):
    """Rows taken from the results table keep the values they were run with: a
    [[where]] added after them labels the runs it changes, not the finished ones (whose
    table had no column for its key: they ran with [set]'s value, not the new one)."""
    import dataclasses

    csv_path = tmp_path / "table.csv"
    plain = tmp_path / "two.toml"
    plain.write_text(SWEEP)
    sw = dataclasses.replace(sweep_mod.load(plain), csv=csv_path)
    sweep_mod.write_csv(sw, {0: {"state": "jammed"}, 1: {"state": "liquid"}})
    later = tmp_path / "where.toml"
    later.write_text(WHERE)
    sw2 = dataclasses.replace(sweep_mod.load(later), csv=csv_path)
    recorded = sweep_mod.recorded(sw2)
    assert sorted(recorded) == [0, 1]
    again = sweep_mod.csv_rows(sw2, recorded)
    assert [r["time.dt"] for r in again] == [0.5, 0.5]        # ran before the clause
    fresh = sweep_mod.csv_rows(sw2, {1: {"state": "liquid"}})  # a run made with it
    assert fresh[0]["time.dt"] == 0.25
    sweep_mod.write_csv(sw2, {1: {"state": "liquid"}, 0: recorded[0]})
    again = sweep_mod.csv_rows(sw2, sweep_mod.recorded(sw2))  # and it stays so
    assert [r["time.dt"] for r in again] == ["0.5", "0.25"]


def test_a_where_added_later_does_not_relabel_runs_found_on_disk_or_kept(tmp_path):
    """The two other ways a finished run's row is written again: its run file is found
    complete on this machine and analysed afresh (status ``done``), or the pass has not
    reached it yet and its row is kept as it was. Both keep the value it ran with
    ([set]'s where the table had no column), never the [[where]]'s."""
    import csv
    import dataclasses

    csv_path = tmp_path / "table.csv"
    plain = tmp_path / "two.toml"
    plain.write_text(SWEEP)
    sw = dataclasses.replace(sweep_mod.load(plain), csv=csv_path)
    sweep_mod.write_csv(sw, {0: {"state": "jammed", "status": "ran", "wall": 3.0},
                             1: {"state": "liquid", "status": "ran", "wall": 4.0}})
    later = tmp_path / "where.toml"
    later.write_text(WHERE)
    sw2 = dataclasses.replace(sweep_mod.load(later), csv=csv_path)
    table = sweep_mod.table_rows(sw2)
    committed = sweep_mod.committed_rows(sw2, table)
    # point 1 (the one the clause matches) found complete on disk, point 0 not reached
    found = sweep_mod._keep_history({"state": "liquid", "status": "done", "wall": 0.1},
                                    committed[1], sw2.where_keys)
    sweep_mod.write_csv(sw2, {1: found}, kept=table)
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["time.dt"] for r in rows] == ["0.5", "0.5"]
    assert [float(r["wall"]) for r in rows] == [3.0, 4.0]      # their compute, kept
    # a rerun of point 1 (a retry) is labelled with the clause's value
    sweep_mod.write_csv(sw2, {1: {"state": "liquid", "status": "ran", "wall": 5.0}},
                        kept=sweep_mod.table_rows(sw2))
    with open(csv_path, newline="") as fh:
        assert [r["time.dt"] for r in csv.DictReader(fh)] == ["0.5", "0.25"]


def test_a_retried_run_that_fails_again_records_its_own_compute():
    """A point whose committed row failed and whose retry failed anew records the retry's
    compute; a failure only found on disk (no compute now) keeps the committed one."""
    row = {"state": "diverged", "status": "failed", "wall": "785.9"}
    retried = sweep_mod._keep_history({"status": "failed", "message": "m", "wall": 1560.0}, row)
    assert retried["wall"] == 1560.0
    found = sweep_mod._keep_history({"status": "failed", "message": "m", "wall": 0.0}, row)
    assert found["wall"] == 785.9


def test_rows_copied_from_another_sweep_are_recorded_not_run(tmp_path):
    """runs/copy_rows.py appends the matching rows of one sweep's table to another's,
    marked as copied with no compute; the second sweep then records those points (its
    restart takes them like its own rows) and leaves the others to run."""
    import csv
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "copy_rows", Path(__file__).parents[1] / "runs" / "copy_rows.py")
    cr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cr)
    for name, mode in (("src", "shape"), ("dst", "velocity")):
        text = SWEEP.replace('name = "two"', f'name = "{name}"\ncsv = "{name}.csv"')
        (tmp_path / f"{name}.toml").write_text(
            text.replace('"model.polarity.mode" = "velocity"', f'"model.polarity.mode" = "{mode}"'))
    cols = ["model.alpha", "model.zeta", "cells", "duration", "t_min", "rearrangement_rate",
            "deformation", "speed", "vicsek", "state", "status", "wall"]
    with open(tmp_path / "src.csv", "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        w.writerow(["0", "0", "8", "12", "4", "0.1", "0.6", "0.001", "0.3", "jammed", "ran", "5"])
        w.writerow(["0.08", "0", "8", "12", "4", "0.9", "0.9", "0.05", "0.9", "flocking", "ran", "6"])
    assert cr.main([str(tmp_path / "src.toml"), str(tmp_path / "dst.toml"),
                    "--match", "model.alpha=0", "--why", "no polar force"]) == 0
    dst = sweep_mod.load(tmp_path / "dst.toml")
    with open(tmp_path / "dst.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["model.alpha"] for r in rows] == ["0"]
    assert rows[0]["status"] == "copied from src: no polar force" and rows[0]["wall"] == "0"
    rec = sweep_mod.recorded(dst)
    assert list(rec) == [0] and rec[0]["speed"] == 0.001
    assert rec[0]["status"].startswith("copied from src")
    # a second copy finds the point recorded and appends nothing
    cr.main([str(tmp_path / "src.toml"), str(tmp_path / "dst.toml"),
             "--match", "model.alpha=0", "--why", "no polar force"])
    assert (tmp_path / "dst.csv").read_text().count("\n") == 2


def test_a_run_stopped_in_its_relaxation_resumes_there(sweep_file, tmp_path):
    """A sweep stopped while a run relaxes leaves the relaxation's checkpoint and no
    ``.part.nc``: the next pass continues that relaxation (status ``resumed``) and
    gives the run of an uninterrupted pass bit for bit."""
    from spectralcells import checkpoint as ck
    from spectralcells import scene as scene_mod
    from spectralcells.simulation import Simulation, initial_state, start_relaxation

    sw = sweep_mod.load(sweep_file, out=str(tmp_path / "runs"))
    point = sw.points()[1]
    overrides = {**sw.set, **point, "cells.relax": 10.0,
                 "output.checkpoint_interval": 1.0}
    scene = scene_mod.loads(sw.base_toml, overrides)
    ref = tmp_path / "ref" / "point.nc"
    whole = sweep_mod._run_point(sw.base_toml, overrides, str(ref), 4, {})
    path = tmp_path / "cut" / "point.nc"
    path.parent.mkdir()
    part = path.with_name("point.part.nc")
    from conftest import StopAt, Stopped

    sim = Simulation(scene)
    rel = start_relaxation(scene, sim.geometry)
    saver = ck.Checkpointer(ck.checkpoint_path(part), scene, scene.checkpoint_every,
                            relaxation=rel, overrides=overrides)
    with pytest.raises(Stopped):
        initial_state(scene, sim, [saver, StopAt(13)], relaxation=rel)
    with np.load(ck.checkpoint_path(part)) as z:
        assert str(z["phase"]) == "relax" and int(z["step"]) == 12
    assert not part.exists()
    got = sweep_mod._run_point(sw.base_toml, overrides, str(path), 4, {})
    assert got["status"] == "resumed"
    assert got["speed"] == whole["speed"] and got["deformation"] == whole["deformation"]
    with xr.open_dataset(ref) as a, xr.open_dataset(path) as b:
        np.testing.assert_array_equal(a.com_x.values, b.com_x.values)


def test_the_points_of_a_seed_share_one_relaxation_bit_for_bit(sweep_file, tmp_path):
    """Both points relax seed 0's layer alike (alpha is off in the passive
    relaxation): the sweep keeps one relaxed state beside its run directory, and each
    point's run is bit for bit the run of the same scene that relaxed by itself."""
    import netCDF4

    from spectralcells.runner import run_scene

    out = tmp_path / "runs"
    sw = sweep_mod.load(sweep_file, out=str(out))
    sweep_mod.run(sw, workers=1, plots=False, log=lambda m: None)
    kept = sorted((tmp_path / "relaxed").glob("*.npz"))
    assert len(kept) == 1 and kept[0].with_suffix(".toml").is_file()
    for point in sw.points():
        alone = tmp_path / f"alone_{point['model.alpha']}.nc"
        run_scene(sw.scene(point), alone, progress=False, png=False, quiet=True)
        with netCDF4.Dataset(sw.run_path(point)) as a, netCDF4.Dataset(alone) as b:
            for v in ("phi", "com_x", "com_y", "theta"):
                assert np.array_equal(a[v][:], b[v][:]), v


def test_runs_that_relax_alike_are_not_started_together(tmp_path):
    """seed x alpha: the two seeds' first runs go first (each relaxes its layer), their
    second runs after, reading those relaxations; an interrupted run before them, a
    complete one (only analysed) before all, and it counts for no relaxation."""
    from spectralcells.checkpoint import checkpoint_path

    p = tmp_path / "s.toml"
    p.write_text(SWEEP.replace('"model.alpha" = [0.0, 0.08]',
                               'seed = [1, 2]\n"model.alpha" = [0.0, 0.08]'))
    sw = sweep_mod.load(p, out=str(tmp_path / "runs"))
    assert [(q["seed"], q["model.alpha"]) for q in sw.points()][:2] == [(1, 0.0), (1, 0.08)]
    assert sweep_mod.submission_order(sw, [0, 1, 2, 3]) == [0, 2, 1, 3]
    part = sw.run_path(sw.points()[3])
    ckpt = checkpoint_path(part.with_name(part.stem + ".part.nc"))
    ckpt.parent.mkdir(parents=True)
    ckpt.write_bytes(b"")
    assert sweep_mod.submission_order(sw, [0, 1, 2, 3]) == [3, 0, 2, 1]
    # a complete run relaxes nothing: seed 1's other run is then the first to relax it
    sw.run_path(sw.points()[0]).write_bytes(b"")
    assert sweep_mod.submission_order(sw, [0, 1, 2, 3]) == [0, 3, 1, 2]


def test_a_stop_file_checkpoints_the_runs_and_the_sweep_resumes_them(sweep_file, tmp_path):
    """OUT/STOP (which SIGINT and SIGTERM write): the running run checkpoints within ten
    steps and the one not begun is not begun; the sweep raises SweepStopped, removes the
    file and records neither; run again, it finishes both, the stopped one bit for bit
    the run never stopped."""
    import threading
    import time

    import netCDF4

    from spectralcells.runner import run_scene

    p = tmp_path / "long.toml"
    p.write_text(SWEEP.replace('"time.duration" = 12', '"time.duration" = 400'))
    out = tmp_path / "runs"
    sw = sweep_mod.load(p, out=str(out))
    first = sw.run_path(sw.points()[0])
    part = first.with_name(first.stem + ".part.nc")

    def stop_when_running():
        t0 = time.monotonic()
        while not part.exists() and time.monotonic() - t0 < 60:
            time.sleep(0.005)
        (out / sweep_mod.STOP_FILE).touch()

    threading.Thread(target=stop_when_running, daemon=True).start()
    logs = []
    with pytest.raises(sweep_mod.SweepStopped) as exc:
        sweep_mod.run(sw, workers=1, plots=False, log=logs.append)
    assert exc.value.left == 2
    assert not (out / sweep_mod.STOP_FILE).exists()
    assert part.exists() and not first.exists()
    assert any(m.startswith("[stopped] ") and "checkpointed" in m for m in logs), logs
    second = sw.run_path(sw.points()[1])
    assert not second.with_name(second.stem + ".part.nc").exists()     # not begun
    assert _csv_rows(out / "two.csv") == []
    sweep_mod.run(sw, workers=1, plots=False, log=logs.append)
    alone = tmp_path / "alone.nc"
    run_scene(sw.scene(sw.points()[0]), alone, progress=False, png=False, quiet=True)
    with netCDF4.Dataset(first) as a, netCDF4.Dataset(alone) as b:
        assert np.array_equal(a["phi"][:], b["phi"][:])
        assert np.array_equal(a["com_x"][:], b["com_x"][:])


def _csv_rows(path):
    import csv

    if not path.exists():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_sigterm_to_the_sweep_command_stops_it_with_a_checkpoint(tmp_path):
    """``kill PID`` of ``spectralcells sweep``: exit 130, the running run checkpointed
    (the dask workers are never signalled: the command asks them through OUT/STOP)."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from spectralcells.checkpoint import checkpoint_path

    p = tmp_path / "long.toml"
    p.write_text(SWEEP.replace('"time.duration" = 12', '"time.duration" = 2000'))
    out = tmp_path / "runs"
    part = out / "alpha=0_zeta=0.part.nc"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1]))
    proc = subprocess.Popen([sys.executable, "-m", "spectralcells", "sweep", str(p),
                             "--out", str(out), "--no-plot"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    t0 = time.monotonic()
    while not part.exists() and time.monotonic() - t0 < 120 and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    text, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130, text
    assert "stopping: each run writes a checkpoint" in text and "[stopped]" in text, text
    assert checkpoint_path(part).exists() and not (out / "STOP").exists()


def test_a_resumed_run_counts_the_compute_of_its_earlier_legs(sweep_file, tmp_path):
    """Each checkpoint records the wall seconds the run has taken, all its legs: a run
    resumed from it adds its own, and the sweep's ``wall`` is the whole run's, not the
    last leg's (the earlier leg's record is set to 1000 s here to tell them apart)."""
    import shutil

    from spectralcells import checkpoint as ck
    from spectralcells import scene as scene_mod
    from spectralcells.runner import run_scene

    sw = sweep_mod.load(sweep_file, out=str(tmp_path / "runs"))
    overrides = {**sw.set, **sw.points()[0], "output.checkpoint_interval": 1.0}
    scene = scene_mod.loads(sw.base_toml, overrides)
    path = tmp_path / "cut" / "point.nc"
    part = path.with_name("point.part.nc")
    ckpt = ck.checkpoint_path(part)
    stop = tmp_path / "STOP"
    stop.touch()
    with pytest.raises(ck.RunInterrupted):
        run_scene(scene, part, force=True, progress=False, png=False, quiet=True,
                  stop_file=stop)
    stop.unlink()
    assert 0.0 < ck.compute_of(ckpt) < 60.0
    with np.load(ckpt) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["compute_s"] = np.float64(1000.0)
    arrays["checksum"] = np.array(ck.checksum(arrays))
    with open(ckpt, "wb") as fh:
        np.savez(fh, **arrays)
    assert ck.load(ckpt).compute == 1000.0
    # the runner: the checkpoint of the resumed leg's end carries the earlier legs
    twin = tmp_path / "twin"
    twin.mkdir()
    for f in (part, ckpt):
        if f.exists():
            shutil.copy(f, twin / f.name)
    run_scene(scene, twin / part.name, resume=True, progress=False, png=False, quiet=True)
    assert 1000.0 < ck.compute_of(twin / ckpt.name) < 1060.0
    # the sweep: the run's wall
    got = sweep_mod._run_point(sw.base_toml, overrides, str(path), 4, {})
    assert got["status"] == "resumed"
    assert 1000.0 < got["wall"] < 1060.0
    # a checkpoint that records none (an older version's), or none at all: unknown
    del arrays["compute_s"]
    arrays["checksum"] = np.array(ck.checksum(arrays))
    with open(ckpt, "wb") as fh:
        np.savez(fh, **arrays)
    assert ck.load(ckpt).compute is None and ck.compute_of(ckpt) is None
    assert ck.compute_of(tmp_path / "none.npz") is None


def test_the_dry_run_says_which_runs_find_their_relaxation_kept(sweep_file, tmp_path,
                                                                capsys):
    """Before any run both points relax; once the first has run, the second finds the
    seed's relaxed state kept (alpha is off in the relaxation), and says so."""
    from spectralcells.cli import main

    out = tmp_path / "out"
    sw = sweep_mod.load(sweep_file, out=str(out))

    def listing():
        assert main(["sweep", str(sweep_file), "--dry-run", "--out", str(out)]) == 0
        return [line for line in capsys.readouterr().out.splitlines()
                if line.startswith(("to do", "done"))]

    assert all(line.endswith("[relaxes]") for line in listing())
    first = sw.points()[0]
    sweep_mod._run_point(sw.base_toml, sw.overrides(first), str(sw.run_path(first)), 4, {})
    done, second = listing()
    assert done.startswith("done ") and "[" not in done
    assert second.startswith("to do") and second.endswith("[its relaxation is kept]"), second


def test_a_suspended_local_cluster_keeps_its_workers():
    """A sweep suspended longer than the scheduler's heartbeat deadline (Ctrl-Z, a
    laptop asleep) comes back with the same workers, so no run is killed before it
    can checkpoint. The deadline is shortened to 1 s here (the scheduler makes it at least
    ten heartbeats, 5 s): the sweep's LocalCluster must not have one at all."""
    import os
    import signal
    import time

    import dask

    with dask.config.set({"distributed.scheduler.worker-ttl": "1s"}):
        client, cluster = sweep_mod._client(None, 1)
    try:
        before = client.run(os.getpid)
        (addr, pid), = before.items()
        os.kill(pid, signal.SIGSTOP)
        try:
            time.sleep(9.0)   # beyond the 5 s deadline, checked every second
        finally:
            os.kill(pid, signal.SIGCONT)
        time.sleep(1.0)
        assert client.submit(lambda x: x + 1, 1).result(timeout=30) == 2
        assert client.run(os.getpid) == before   # not restarted by the scheduler
    finally:
        client.close()
        cluster.close()


GROWING = """
name = "growing"
t_min = 40
[set]
"domain.size" = [54, 54]
"cells.count" = 58
"cells.relax" = 50
"time.dt" = 0.5
"time.scheme" = "sbdf2"
"time.duration" = 60
"time.output_interval" = 5
"output.checkpoint_interval" = 10
"model.alpha" = 0.2
"model.zeta" = 0.08
"model.omega" = 0.005
"model.polarity.mode" = "velocity"
"model.polarity.D_pol" = 0.005
"numerics.window" = 16
"numerics.planner" = "estimate"
"numerics.wisdom" = false
"guards.every" = 5
[grid]
seed = [1]
"""


def test_a_run_that_outgrew_its_windows_goes_on_on_larger_ones_when_retried(tmp_path, capsys):
    """A run the window guard stopped (windows of 16) is not started again once a
    [[where]] gives it larger windows and the sweep retries its failures: the dry run
    says it resumes from the failed run's checkpoint on the grown windows, and the run
    goes on from there to its end (its compute counts the failed leg), its failure note
    and files gone."""
    from spectralcells.checkpoint import compute_of
    from spectralcells.cli import main

    (tmp_path / "g.toml").write_text(GROWING)
    out = tmp_path / "runs"
    sw = sweep_mod.load(tmp_path / "g.toml", out=str(out))
    pt = sw.points()[0]
    path = sw.run_path(pt)
    res = sweep_mod._run_point(sw.base_toml, sw.overrides(pt), str(path), sw.t_min, {})
    assert res["status"] == "failed" and "numerics.window than 16" in res["message"]
    failed_ckpt = path.with_name(path.stem + ".failed.ckpt.npz")
    earlier = compute_of(failed_ckpt)
    assert earlier > 0

    (tmp_path / "g.toml").write_text(GROWING + """[[where]]
match = {seed = [1]}
set = {"numerics.window" = 24}
""")
    sw = sweep_mod.load(tmp_path / "g.toml", out=str(out))
    assert main(["sweep", str(tmp_path / "g.toml"), "--dry-run", "--out", str(out)]) == 0
    assert "[resumes" not in capsys.readouterr().out     # without --retry-failed: not retried
    assert main(["sweep", str(tmp_path / "g.toml"), "--dry-run", "--retry-failed",
                 "--out", str(out)]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("to do")][0]
    assert line.endswith("[resumes from the failed run's checkpoint at t = 30 of 60 on "
                         "windows grown from 16 to 24]"), line
    res = sweep_mod._run_point(sw.base_toml, sw.overrides(pt), str(path), sw.t_min, {},
                               retry_failed=True)
    assert res["status"] == "resumed" and res["wall"] > earlier
    assert np.isfinite(res["deformation"])
    names = sorted(p.name for p in out.iterdir() if not p.name.endswith((".lock", ".pid")))
    assert names == [path.name], names
    with xr.open_dataset(path) as ds:
        assert float(ds.time[-1]) == 60.0
        assert "(windows grown from 16 to 24 at t = 30)" in ds.attrs["history"]


def test_a_sweep_file_takes_the_set_of_its_base(tmp_path):
    """``base`` names another sweep file whose [set] (over its own base's) and scene this
    file takes, its own [set] overriding them; its grid, results and name stay its own.
    A missing base and a circle of bases are errors naming the file."""
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "s.toml").write_text("[cells]\ncount = 8\n")
    (tmp_path / "a.toml").write_text(SWEEP.replace('name = "two"', 'name = "a"\nscene = '
                                                   '"scenes/s.toml"'))
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "b.toml").write_text('name = "b"\nbase = "../a.toml"\n[set]\n"time.duration" = 6\n'
                                '[grid]\nseed = [1, 2]\n')
    (sub / "c.toml").write_text('name = "c"\nbase = "b.toml"\n[set]\n"cells.relax" = 2\n'
                                '[grid]\nseed = [3]\n')
    a = sweep_mod.load(tmp_path / "a.toml")
    c = sweep_mod.load(sub / "c.toml")
    assert c.name == "c" and c.grid == {"seed": [3]} and c.csv.name == "c.csv"
    assert c.set == {**a.set, "time.duration": 6, "cells.relax": 2}
    assert c.base_toml == a.base_toml != ""
    scene = c.scene(c.points()[0])
    assert (scene.cells.count, scene.time.duration, scene.cells.relax, scene.seed) == \
        (8, 6.0, 2.0, 3)
    (sub / "d.toml").write_text('base = "nowhere.toml"\n[grid]\nseed = [1]\n')
    with pytest.raises(SceneError, match="d.toml: base 'nowhere.toml' not found"):
        sweep_mod.load(sub / "d.toml")
    (sub / "e.toml").write_text('base = "f.toml"\n[grid]\nseed = [1]\n')
    (sub / "f.toml").write_text('base = "e.toml"\n[grid]\nseed = [1]\n')
    with pytest.raises(SceneError, match="leads back to itself"):
        sweep_mod.load(sub / "e.toml")


def test_a_sweep_that_grows_windows_continues_a_run_that_outgrew_them(tmp_path, capsys):
    """With ``grow_windows = true`` a run the window check stops on windows of 16 goes on
    from its checkpoint at t = 30 on the windows the check asks for (24, the box less
    five radii being 34), in the same pass, and its row records them; a checkpoint on
    grown windows resumes on those, not on its scene's; and a failure found from before
    is retried on grown windows."""
    from spectralcells import checkpoint as ck
    from spectralcells import scene as scene_mod
    from spectralcells.cli import main
    from spectralcells.simulation import initial_state

    grows = GROWING.replace('name = "growing"', 'name = "growing"\ngrow_windows = true')
    (tmp_path / "bad.toml").write_text(grows.replace("grow_windows = true",
                                                     'grow_windows = "yes"'))
    with pytest.raises(SceneError, match="grow_windows must be true or false"):
        sweep_mod.load(tmp_path / "bad.toml")
    (tmp_path / "g.toml").write_text(grows)
    out = tmp_path / "runs"
    sw = sweep_mod.load(tmp_path / "g.toml", out=str(out))
    assert sw.grow_windows and sw.where_keys == ["numerics.window"]
    pt = sw.points()[0]
    path = sw.run_path(pt)
    res = sweep_mod._run_point(sw.base_toml, sw.overrides(pt), str(path), sw.t_min, {},
                               grow=True)
    assert res["status"] == "ran" and res["where"] == {"numerics.window": 24.0}
    assert len(res["grew"]) == 1 and res["grew"][0].endswith(
        "outgrew 16 at t = 32.5, went on on 24"), res["grew"]
    assert sorted(p.name for p in out.iterdir() if p.suffix == ".nc") == [path.name]
    with xr.open_dataset(path) as ds:
        assert float(ds.time[-1]) == 60.0
        assert "(windows grown from 16 to 24 at t = 30)" in ds.attrs["history"]
    row = sweep_mod.csv_rows(sw, {0: res})[0]
    assert row["numerics.window"] == 24.0
    # found complete, the run says the windows it ended on
    again = sweep_mod._run_point(sw.base_toml, sw.overrides(pt), str(path), sw.t_min, {},
                                 grow=True)
    assert again["status"] == "done" and again["where"] == {"numerics.window": 24.0}

    # a checkpoint on grown windows: the scene goes on on them, and on larger ones still
    # where the run outgrew them; a checkpoint of another scene leaves the scene as it is
    scene = sw.scene(pt)
    sc24 = scene.with_overrides({"numerics.window": 24.0})
    sim, st = initial_state(sc24.with_overrides({"cells.relax": 1.0}))
    ckpt = ck.save(tmp_path / "c.ckpt.npz", sc24, st)
    assert sweep_mod._grown_scene(scene, ckpt).numerics.window == 24.0
    assert sweep_mod._grown_scene(scene, ckpt, outgrown=True).numerics.window == 34.0
    other = ck.save(tmp_path / "o.ckpt.npz", sc24.with_overrides({"time.dt": 0.25}), st)
    assert sweep_mod._grown_scene(scene, other) is scene
    assert sweep_mod._grown_scene(sc24.with_overrides({"numerics.window": 32.0}),
                                  ckpt).numerics.window == 32.0   # the scene's are larger

    # an older failure on windows of 16, retried: listed and run on grown windows
    path2 = out / "seed=1_b.nc"
    res = sweep_mod._run_point(sw.base_toml, sw.overrides(pt), str(path2), sw.t_min, {})
    assert res["status"] == "failed"
    assert sweep_mod._outgrown(path2, scene) is None
    assert sweep_mod._outgrown(path2, scene, grow=True) is not None
    assert sweep_mod._progress(path2, scene, retry_failed=True, grow=True).endswith(
        "[resumes from the failed run's checkpoint at t = 30 of 60 on windows grown from "
        "16 to 24]")
    res = sweep_mod._run_point(sw.base_toml, sw.overrides(pt), str(path2), sw.t_min, {},
                               retry_failed=True, grow=True)
    assert res["status"] == "resumed" and res["where"] == {"numerics.window": 24.0}
