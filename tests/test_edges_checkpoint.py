"""A damaged checkpoint is refused before anything is written: exit 2, one line, and
the output and the checkpoint stay byte for byte as they were."""
import numpy as np
import pytest

from spectralcells import checkpoint as ck
from spectralcells.cli import main

SCENE = """
name = "ck"
seed = 3
[domain]
size = [32, 32]
[time]
dt = 0.25
duration = 5
scheme = "sbdf2"
output_interval = 1
[cells]
count = 4
relax = 2
[numerics]
planner = "estimate"
wisdom = false
"""


@pytest.fixture
def finished(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    out = tmp_path / "x.nc"
    assert main(["run", str(scene), "--out", str(out), "--no-progress", "--no-png"]) == 0
    return scene, out, ck.checkpoint_path(out)


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def _rewrite(path, arrays, fresh_checksum):
    arrays = dict(arrays)
    if fresh_checksum:
        arrays["checksum"] = np.array(ck.checksum(arrays))
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _nan(a):
    a["phih"] = a["phih"].copy()
    a["phih"][1, 3, 2] = np.nan


def _shape(a):
    a["phih"] = a["phih"][:, :-1]


def _dtype(a):
    a["phih"] = a["phih"].astype(np.complex64)


def _theta(a):
    a["theta"] = np.zeros(7)


def _level(a):
    a["level0_Nh"] = np.full_like(a["level0_Nh"], np.inf)


def _bits(a):
    a["theta"] = a["theta"] + 1e-3     # changed after the checksum was taken


@pytest.mark.parametrize("damage,fresh,needle", [
    (_nan, True, "phih holds NaN or Inf"),
    (_shape, True, "phih has shape (4, 31, 17), the scene needs (4, 32, 17)"),
    (_dtype, True, "phih has dtype complex64, the scene needs complex128"),
    (_theta, True, "theta has shape (7,), the scene needs (4,)"),
    (_level, True, "level0_Nh holds NaN or Inf"),
    (_bits, False, "do not match its checksum"),
])
def test_damaged_checkpoint_exits_2_and_changes_nothing(finished, capsys, damage, fresh, needle):
    scene, out, path = finished
    arrays = _arrays(path)
    damage(arrays)
    _rewrite(path, arrays, fresh)
    before = out.read_bytes(), path.read_bytes()
    capsys.readouterr()
    rc = main(["run", str(scene), "--out", str(out), "--resume", "--no-progress", "--no-png",
               "--set", "time.duration=10"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert needle in err and "--force" in err and len(err.strip().splitlines()) == 1, err
    assert (out.read_bytes(), path.read_bytes()) == before


def test_truncated_checkpoint_is_unreadable(finished, capsys):
    scene, out, path = finished
    path.write_bytes(path.read_bytes()[:-100])
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["run", str(scene), "--out", str(out), "--resume", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "is unreadable" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == before


def test_checkpoint_checksum_covers_every_array(tmp_path):
    a = {"x": np.arange(3.0), "y": np.array("text")}
    c = ck.checksum(a)
    assert c == ck.checksum({**a, "checksum": np.array("anything")})
    assert c != ck.checksum({**a, "x": np.arange(3.0) + np.array([0, 0, 1e-9])})
    assert c != ck.checksum({**a, "x": np.arange(3, dtype=np.float32)})
    assert c != ck.checksum({**a, "x": np.arange(3.0).reshape(3, 1)})
