"""Scene edges: an output interval that does not divide the duration is refused (by
run and sweep, before anything is written) like a dt that does not divide it; a checkpoint interval need not divide it, because the
end state is always checkpointed."""
import numpy as np
import pytest

from spectralcells import checkpoint as ck
from spectralcells import scene as S
from spectralcells.cli import main


@pytest.mark.parametrize("interval,duration,hint", [(3, 500, "e.g. 2.5"), (0.75, 2, "e.g. 0.5"),
                                                     (50, 20, "e.g. 20")])
def test_output_interval_must_divide_the_duration(interval, duration, hint):
    s = S.loads(f"[time]\ndt = 0.25\nduration = {duration}\noutput_interval = {interval}\n")
    with pytest.raises(S.SceneError) as exc:
        S.check_output_interval(s)
    msg = str(exc.value)
    assert msg.startswith(f"time.output_interval = {interval:g} does not divide "
                          f"time.duration = {duration:g}")
    assert "final state would never be written" in msg and hint in msg and "\n" not in msg


def test_output_interval_probe_exits_2_with_one_line(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text("[time]\nduration = 500\noutput_interval = 3\ndt = 0.5\n")
    out = tmp_path / "x.nc"
    assert main(["run", str(scene), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spectralcells: error: time.output_interval = 3 does not divide")
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_dividing_intervals_and_zero_duration_are_accepted():
    S.check_output_interval(S.loads("[time]\ndt = 0.25\nduration = 500\noutput_interval = 2.5\n"))
    S.check_output_interval(S.loads("[time]\ndt = 0.25\nduration = 0\noutput_interval = 3\n"))


def test_sweep_refuses_a_point_whose_interval_does_not_divide(tmp_path, capsys):
    from spectralcells.cli import main as cli
    (tmp_path / "base.toml").write_text("[time]\ndt = 0.5\nduration = 10\noutput_interval = 2\n")
    sw = tmp_path / "sw.toml"
    sw.write_text('scene = "base.toml"\n[grid]\n"time.duration" = [10, 11]\n')
    assert cli(["sweep", str(sw), "--out", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err
    assert "time.output_interval = 2 does not divide time.duration = 11" in err
    assert not (tmp_path / "runs").exists()


def test_checkpoint_interval_that_does_not_divide_still_checkpoints_the_end(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[domain]\nsize = [24, 24]\n[time]\ndt = 0.5\nduration = 5\n'
                     'output_interval = 1\n[cells]\ncount = 2\nrelax = 0\n'
                     '[numerics]\nplanner = "estimate"\nwisdom = false\n'
                     '[output]\ncheckpoint_interval = 2\n')
    out = tmp_path / "x.nc"
    assert main(["run", str(scene), "--out", str(out), "--no-progress", "--no-png"]) == 0
    with np.load(ck.checkpoint_path(out)) as z:
        assert int(z["step"]) == 10 and float(z["time"]) == 5.0


def test_field_size_bound_counts_the_windows_not_the_box():
    """10^4 cells on a 710 x 710 box are 5e9 values on the box (refused, with the way
    out in the message) but 1e7 on windows of 32 (accepted)."""
    from conftest import make_scene
    from spectralcells.scene import SceneError

    big = {"domain.size": [710.0, 710.0], "cells.count": 10000}
    with pytest.raises(SceneError, match="710x710 points.*numerics.window"):
        make_scene("", **big)
    s = make_scene("", **big, **{"numerics.window": 32.0})
    assert s.cells.count == 10000
