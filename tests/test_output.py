"""End to end: `spectralcells run` writes a labelled netCDF dataset, frames as it goes;
`init = "file"` restarts from it; `init = "positions"` places given cells."""
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from spectralcells import physics
from spectralcells.cli import main
from spectralcells.initial import disc_fields
from spectralcells.simulation import initial_state

SCENE = """
name = "tiny"
seed = 3
[domain]
size = [24, 24]
[time]
dt = 0.5
duration = 5
output_interval = 1
[cells]
count = 3
relax = 2
[model]
alpha = 0.05
zeta = 0.02
[numerics]
planner = "estimate"
wisdom = false
"""


@pytest.fixture
def run_tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(SCENE)
    out = tmp_path / "tiny.nc"
    assert main(["run", str(path), "--out", str(out), "--no-progress", "--no-png",
                 "--set", "model.polarity.mode=velocity"]) == 0
    return path, out


def test_run_writes_labelled_dataset(run_tiny):
    path, out = run_tiny
    with xr.open_dataset(out) as ds:
        assert ds.phi.dims == ("time", "cell", "y", "x")
        assert ds.phi.dtype == np.float32
        assert ds.phi.encoding.get("zlib") is True
        assert {k: ds.sizes[k] for k in ("time", "cell", "y", "x")} == \
            {"time": 6, "cell": 3, "y": 24, "x": 24}
        # the neighbour record: every frame has its offset and count
        assert ds.contact_count.dims == ("time",)
        assert int(ds.contact_count.sum()) == ds.sizes["contact"]
        assert np.allclose(ds.time, np.arange(6) * 1.0)
        for name in ("com_x", "com_y", "vel_x", "vel_y", "theta", "area", "D_xx", "D_xy"):
            assert ds[name].dims == ("time", "cell"), name
            assert "units" in ds[name].attrs and "long_name" in ds[name].attrs
        assert ds.x.attrs["units"] and ds.time.attrs["units"]
        assert ds.attrs["model_alpha"] == 0.05
        assert ds.attrs["model_polarity_mode"] == "velocity"
        assert "[model.polarity]" in ds.attrs["scene_toml"]
        # the series are consistent with the stored fields
        phi = ds.phi.isel(time=-1).values.astype(float)
        area = np.sum(phi ** 2, axis=(1, 2))
        assert np.allclose(area, ds.area.isel(time=-1), rtol=1e-5)
        assert np.all(np.abs(ds.theta) <= np.pi)
        one = ds.phi.sel(cell=1).isel(time=-1)
        assert one.dims == ("y", "x")


def test_existing_output_is_not_overwritten(run_tiny, capsys):
    path, out = run_tiny
    before = out.read_bytes()
    assert main(["run", str(path), "--out", str(out), "--no-progress", "--no-png"]) == 2
    assert "--force" in capsys.readouterr().err
    assert out.read_bytes() == before


def test_init_from_file_continues_from_last_frame(run_tiny, tmp_path):
    path, out = run_tiny
    from spectralcells import scene as S
    s = S.load(path, ["cells.init=file", f"cells.file={out}", "cells.relax=0"])
    sim, st = initial_state(s)
    with xr.open_dataset(out) as ds:
        last = ds.phi.isel(time=-1).values
        theta = ds.theta.isel(time=-1).values
    assert np.allclose(sim.grid.irfft2(st.phih), last, atol=1e-6)
    assert np.array_equal(st.theta, theta)
    bad = S.load(path, ["cells.init=file", f"cells.file={path}", "cells.relax=0"])
    with pytest.raises(S.SceneError, match="not a readable netCDF"):
        initial_state(bad)


def test_positions_init_places_given_discs():
    from spectralcells import scene as S
    s = S.loads(SCENE, ["cells.init=positions", "cells.count=2",
                        "cells.positions=[[5.0, 6.0], [17.0, 12.5]]", "cells.radii=[3.0, 4.0]",
                        "cells.relax=0"])
    sim, st = initial_state(s)
    cx, cy = physics.centre_of_mass(st.phih, sim.grid)
    assert np.allclose(cx, [5.0, 17.0], atol=1e-6) and np.allclose(cy, [6.0, 12.5], atol=1e-6)
    expected = disc_fields(sim.grid, [(5.0, 6.0), (17.0, 12.5)], [3.0, 4.0], s.model.lam)
    assert np.allclose(sim.grid.irfft2(st.phih), expected, atol=1e-3)


def test_module_entry_point_and_user_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[model]\nalpah = 1\n")
    r = subprocess.run([sys.executable, "-m", "spectralcells", "run", str(bad)],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "model.alpah" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_block_writes_give_the_file_of_frame_by_frame_writes(tmp_path, monkeypatch):
    """The writer holds frames and writes a block at a time: the file is the same,
    value for value, whether a block is one frame, four (not a divisor of the 6
    frames, so the last block is short) or all."""
    from spectralcells.observers import NetCDFWriter

    path = tmp_path / "tiny.toml"
    path.write_text(SCENE + "[output]\ncheckpoint_interval = 0\n")
    files = {}
    for block in (1, 4, 1000):
        monkeypatch.setattr(NetCDFWriter, "block_frames", block)
        out = tmp_path / f"b{block}.nc"
        assert main(["run", str(path), "--out", str(out), "--no-progress", "--no-png"]) == 0
        files[block] = xr.load_dataset(out)
    ref = files[1]
    assert ref.sizes["time"] == 6 and "contact_start" in ref
    for block in (4, 1000):
        for name, var in ref.data_vars.items():
            np.testing.assert_array_equal(files[block][name].values, var.values, err_msg=name)


def test_the_substeps_variable_counts_the_extra_steps(tmp_path):
    """With ``time.max_displacement`` set, ``substeps`` holds per frame the extra steps taken
    since the frame before: the lone fast cell at ``dt = 0.5`` (pointwise speeds near
    2, a displacement near 1 per step against the limit 0.4) takes each step as at least three,
    so each frame of two steps counts at least four extra; without ``time.max_displacement``
    the variable is absent."""
    from conftest import local_cells_scene
    from spectralcells.runner import run_scene

    fast = {"model.zeta": 0.0, "model.alpha": 2.0, "model.xi": 1.0,
            "model.polarity.D_pol": 0.0, "time.duration": 6.0}
    out = tmp_path / "fast.nc"
    state = run_scene(local_cells_scene(1, **fast, **{"time.max_displacement": 0.4}), out,
                      progress=False, png=False)
    with xr.open_dataset(out) as ds:
        n = ds.substeps.values
    assert n[0] == 0 and len(n) == 7                 # frame 0 is before any step
    assert (n[1:] >= 4).all() and (n[1:] <= 2 * 63).all()
    assert state.step == 12
    plain = tmp_path / "plain.nc"
    run_scene(local_cells_scene(1, **{"model.zeta": 0.0}), plain, progress=False, png=False)
    with xr.open_dataset(plain) as ds:
        assert "substeps" not in ds
