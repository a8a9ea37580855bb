"""Small edges: touching cells never share a colour, every figure has labelled axes,
a single cell is not called jammed, "1 cell"."""
import numpy as np
import pytest
import xarray as xr

from conftest import TINY
from spectralcells import scene as S
from spectralcells.analysis import state_label, summary
from spectralcells.cli import main
from spectralcells.plotting import colour_cells, touching
from spectralcells.runner import run_scene

MONOLAYER = """
seed = 2
[domain]
size = [54, 54]
[time]
dt = 0.5
duration = 2
output_interval = 1
[cells]
count = 58
relax = 20
[numerics]
planner = "estimate"
wisdom = false
"""


@pytest.fixture(scope="module")
def monolayer(tmp_path_factory):
    out = tmp_path_factory.mktemp("mono") / "m.nc"
    run_scene(S.loads(MONOLAYER), out, progress=False, png=False, quiet=True)
    return out


def test_greedy_colouring_never_gives_neighbours_one_colour():
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 58, 200):
        adj = rng.random((n, n)) < min(1.0, 6.0 / n)
        adj = np.triu(adj, 1)
        adj = adj | adj.T
        c = colour_cells(adj, 20)
        i, j = np.nonzero(adj)
        assert np.all(c[i] != c[j])
    full = ~np.eye(25, dtype=bool)               # 25 cells all touching: 25 colours
    assert len(set(colour_cells(full, 20).tolist())) == 25


def test_touching_sees_contacts_across_the_periodic_edge():
    owner = np.zeros((6, 6), dtype=np.int64)
    owner[:, 0] = 1                               # cell 1 on the left column
    owner[:, 5] = 2                               # cell 2 on the right: they meet across x
    inside = owner > 0
    adj = touching(owner, inside, 3)
    assert adj[1, 2] and adj[2, 1] and not adj[0].any()


def test_touching_cells_of_a_monolayer_get_different_colours(monolayer):
    """58 relaxed cells (a confluent layer): the contact graph from the owner map, and
    no two touching cells in one colour, where tab20 at random had to repeat."""
    with xr.open_dataset(monolayer) as ds:
        phi = ds.phi.isel(time=-1).values
    best, owner = phi.max(axis=0), phi.argmax(axis=0)
    adj = touching(owner, best > 0.25, phi.shape[0])
    assert adj.sum(axis=1).min() >= 1 and adj.sum() / 2 > 100   # a confluent layer
    c = colour_cells(adj, 20)
    i, j = np.nonzero(adj)
    assert np.all(c[i] != c[j]) and c.max() < 20


def test_every_figure_has_labelled_axes(monolayer, tmp_path, monkeypatch):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.figure
    seen = []
    orig = matplotlib.figure.Figure.savefig

    def spy(self, *a, **k):
        seen.append([(ax.get_xlabel(), ax.get_ylabel()) for ax in self.axes
                     if ax.get_label() != "<colorbar>"])
        return orig(self, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    src = tmp_path / "m.nc"
    src.write_bytes(monolayer.read_bytes())
    assert main(["plot", str(src), "--fields", "--trajectories"]) == 0
    assert len(seen) == 3
    for axes in seen:
        for xl, yl in axes:
            assert xl and yl, seen


def test_one_cell_is_not_jammed():
    assert state_label(0.0, 1.0, n_cells=1) == "unknown"
    assert state_label(0.0, 0.01, n_cells=58) == "jammed"


def test_one_cell_run_says_1_cell(tmp_path, capsys):
    f = tmp_path / "one.toml"
    f.write_text('[domain]\nsize = [24, 24]\n[time]\ndt = 0.5\nduration = 2\n'
                 'output_interval = 1\n[cells]\ncount = 1\nrelax = 0\n'
                 '[numerics]\nplanner = "estimate"\nwisdom = false\n')
    out = tmp_path / "one.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 0
    assert "1 cell on 24x24" in capsys.readouterr().out
    assert summary(out)["state"] == "unknown"


THIN = TINY.replace('name = "tiny"', 'name = "thin"') + "[output]\nfield_every = 3\n"


def test_thinned_phi_has_its_own_time_and_no_nan_frames(tmp_path):
    """field_every = 3 on 5 frames: phi at frames 0 and 3 and the final one (4), on
    ``time_phi``; analysis maps them back to ``time``; extending the run with --resume
    gives the file an uninterrupted longer run writes."""
    from spectralcells.analysis import field_times, phi_frame

    f = tmp_path / "thin.toml"
    f.write_text(THIN)
    out, longer = tmp_path / "a.nc", tmp_path / "b.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.phi.dims == ("time_phi", "cell", "y", "x")
        assert list(ds.time_phi.values) == [0.0, 1.5, 2.0]
        assert np.isfinite(ds.phi.values).all()
        assert list(field_times(ds)) == [0, 3, 4]
        assert phi_frame(ds, 4).equals(ds.phi.isel(time_phi=-1))
    assert main(["run", str(f), "--out", str(out), "--resume", "--no-progress", "--no-png",
                 "--set", "time.duration=3"]) == 0
    assert main(["run", str(f), "--out", str(longer), "--no-progress", "--no-png",
                 "--set", "time.duration=3"]) == 0
    with xr.open_dataset(out) as a, xr.open_dataset(longer) as b:
        assert list(a.time_phi.values) == [0.0, 1.5, 3.0]
        assert np.array_equal(a.phi.values, b.phi.values)
        assert np.array_equal(a.time_phi.values, b.time_phi.values)
    # a thinned output is a valid cells.file: its last phi frame and the series there
    g = tmp_path / "from.toml"
    g.write_text(THIN.replace('relax = 0', f'relax = 0\ninit = "file"\nfile = "{out}"'))
    assert main(["run", str(g), "--out", str(tmp_path / "c.nc"), "--no-progress",
                 "--no-png"]) == 0


def test_old_files_with_nan_frames_are_still_read(tmp_path):
    """Before time_phi, thinned frames were NaN on ``time``."""
    import netCDF4
    from spectralcells.analysis import field_times

    f = tmp_path / "thin.toml"
    f.write_text(THIN.replace("field_every = 3", "field_every = 1"))
    out = tmp_path / "old.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 0
    with netCDF4.Dataset(out, "a") as ds:
        for k in (1, 2, 4):
            ds["phi"][k] = np.nan
    with xr.open_dataset(out) as ds:
        assert list(field_times(ds)) == [0, 3]
    assert main(["plot", str(out)]) == 0


def test_resume_of_an_older_thinned_file_keeps_its_layout(tmp_path):
    """An older file keeps thinned phi as NaN frames on ``time``: appending to it with
    field_every = 2 writes phi on that axis (there is no time_phi to write to)."""
    import netCDF4
    from spectralcells.observers import NetCDFWriter
    from spectralcells.simulation import Frame, initial_state

    s1 = S.loads(THIN.replace("field_every = 3", "field_every = 1"))
    out = tmp_path / "old.nc"
    run_scene(s1, out, progress=False, png=False, quiet=True)
    with netCDF4.Dataset(out, "a") as ds:
        ds["phi"][1:] = np.nan                    # as an older thinned writer left it
    s2 = S.loads(THIN.replace("field_every = 3", "field_every = 2"))
    sim, st = initial_state(s2)
    st = sim.run(st, 2)                           # frame 2 (t = 1)
    w = NetCDFWriter(out, s2, every=1, mode="a")
    w.start(sim, st, 0)
    w(Frame(st, sim.evaluate(st), sim))
    w.finish(sim, st)
    with xr.open_dataset(out) as ds:
        assert "time_phi" not in ds.variables and ds.phi.dims[0] == "time"
        assert np.isfinite(ds.phi.isel(time=2).values).all()
