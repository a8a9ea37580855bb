"""Bad input to every verb, like ``run`` (tests/test_bad_input.py): ``plot``,
``analyze``, ``sweep`` and ``bench`` exit 2 with one line naming the problem, no
traceback, and touch no file, for missing, foreign, truncated and empty datasets,
out-of-range frame indices and bad options. Cases come from hypothesis."""
import os
import shutil
import tempfile
from pathlib import Path

import netCDF4
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectralcells import scene as S
from conftest import TINY, run_cli
from spectralcells.cli import main
from spectralcells.observers import NetCDFWriter
from spectralcells.runner import run_scene
from spectralcells.simulation import initial_state

SCENE = TINY.replace('name = "tiny"', 'name = "verbs"')
FRAMES = 5                      # t = 0, 0.5, ..., 2



def _snapshot(folder: Path):
    return {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _empty_output(path):
    """The file a run leaves when its writer started but no frame passed (our layout,
    zero frames)."""
    s = S.loads(SCENE)
    sim, state = initial_state(s)
    w = NetCDFWriter(path, s, every=1)
    w.start(sim, state, 0)
    w.finish(sim, state)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("verbs")
    good = d / "good.nc"
    run_scene(S.loads(SCENE), good, progress=False, png=False, quiet=True)
    thinned = d / "thinned.nc"
    run_scene(S.loads(SCENE, {"output.field_every": 2}), thinned, progress=False, png=False,
              quiet=True)
    nofields = d / "nofields.nc"
    run_scene(S.loads(SCENE, {"output.fields": False}), nofields, progress=False, png=False,
              quiet=True)
    empty = d / "empty.nc"
    _empty_output(empty)
    garbage = d / "garbage.nc"
    garbage.write_bytes(os.urandom(700))
    foreign = d / "foreign.nc"
    with netCDF4.Dataset(foreign, "w") as ds:
        ds.createDimension("t", 3)
        ds.createVariable("temperature", "f4", ("t",))[:] = [1, 2, 3]
    latin = d / "latin1.nc"
    latin.write_bytes("température = 3\n".encode("latin-1"))
    (d / "folder.nc").mkdir()
    return {"good": good, "thinned": thinned, "nofields": nofields, "empty": empty,
            "garbage": garbage, "foreign": foreign, "latin1": latin, "folder": d / "folder.nc",
            "missing": d / "missing.nc"}


BAD_DATASETS = ["empty", "garbage", "foreign", "latin1", "folder", "missing", "truncated"]
VERBS = [["plot"], ["plot", "--fields"], ["plot", "--trajectories"], ["plot", "--movie"],
         ["analyze"], ["analyze", "--json"]]
BAD_OPTIONS = {
    "plot": [["--fps", "0"], ["--fps", "-3"], ["--every", "0"], ["--t-min", "nan"],
             ["--time-index", "x"], ["--out", "FOLDER"], ["--out", "NOWHERE/x.png"],
             ["--frobnicate"]],
    "analyze": [["--on", "-1"], ["--off", "0.5"], ["--t-min", "1e9"], ["--t-min", "inf"],
                ["--jammed-below", "nan"], ["--on", "x"], ["--frobnicate"]],
}


@st.composite
def dataset_case(draw):
    """``(verb args, dataset kind, extra args, truncate at)``: one thing wrong."""
    verb = draw(st.sampled_from(VERBS))
    what = draw(st.sampled_from(["dataset", "index", "option"]))
    kind, extra, cut = "good", [], None
    if what == "dataset":
        kind = draw(st.sampled_from(BAD_DATASETS))
        cut = draw(st.floats(0.02, 0.98))
    elif what == "index" and verb[0] == "plot":
        kind = draw(st.sampled_from(["good", "thinned", "nofields"]))
        if kind == "thinned":      # field_every = 2: phi on frames 0, 2, 4 only
            k = draw(st.sampled_from([1, 3, -2, -4]))
        elif kind == "nofields":
            k = draw(st.integers(-FRAMES, FRAMES - 1))
        else:
            k = draw(st.one_of(st.integers(FRAMES, 10 ** 6), st.integers(-10 ** 6, -FRAMES - 1)))
        extra = ["--time-index", str(k)]
    else:
        extra = list(draw(st.sampled_from(BAD_OPTIONS[verb[0]])))
    return verb, kind, extra, cut


def test_bad_datasets_indices_and_options_exit_2_with_one_line(files):
    @settings(max_examples=70, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
    @given(case=dataset_case())
    def check(case):
        verb, kind, extra, cut = case
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            if kind == "truncated":
                data = files["good"].read_bytes()
                src = tmp / "truncated.nc"
                src.write_bytes(data[:max(8, int(cut * len(data)))])
            elif kind in ("folder", "missing"):
                src = tmp / files[kind].name
                if kind == "folder":
                    src.mkdir()
            else:
                src = tmp / files[kind].name
                shutil.copy(files[kind], src)
            extra = [{"FOLDER": str(tmp), "NOWHERE/x.png": str(tmp / "no" / "x.png")}.get(a, a)
                     for a in extra]
            before = _snapshot(tmp)
            rc, err = run_cli([*verb[:1], str(src), *verb[1:], *extra])
            assert rc == 2, (verb, kind, extra, err)
            assert "Traceback" not in err
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("spectralcells"), (verb, kind, err)
            assert _snapshot(tmp) == before, f"{verb} {kind} {extra}: files changed"

    check()


@pytest.mark.parametrize("verb,kind,extra,needle", [
    (["plot"], "missing", [], "does not exist"),
    (["plot"], "folder", [], "is a directory"),
    (["plot"], "garbage", [], "is not a netCDF file"),
    (["analyze"], "latin1", [], "is not a netCDF file"),
    (["analyze"], "foreign", [], "was not written by spectralcells run"),
    (["plot"], "empty", [], "holds no frames"),
    (["analyze"], "empty", [], "holds no frames"),
    (["plot"], "nofields", [], "has no phi fields"),
    (["plot"], "good", ["--time-index", "99"], "--time-index 99 is out of range: the dataset "
                                               "has 5 frames (0 to 4, or -5 to -1 from the end)"),
    (["plot"], "thinned", ["--time-index", "1"], "--time-index 1 has no phi frame"),
    (["analyze"], "good", ["--t-min", "50"], "--t-min 50 is after the last frame"),
    (["plot"], "good", ["--fps", "0"], "--fps must be a positive integer, got 0"),
])
def test_each_dataset_probe_names_the_problem(files, capsys, verb, kind, extra, needle):
    rc = main([verb[0], str(files[kind]), *verb[1:], *extra])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1, err


def test_truncated_output_exits_2_at_every_length(files, tmp_path, capsys):
    data = files["good"].read_bytes()
    for frac in (0.1, 0.3, 0.5, 0.7, 0.9, 0.99):
        src = tmp_path / f"cut{frac}.nc"
        src.write_bytes(data[:int(frac * len(data))])
        for verb in (["plot"], ["analyze"]):
            rc = main([verb[0], str(src)])
            err = capsys.readouterr().err
            assert rc == 2 and len(err.strip().splitlines()) == 1, (frac, verb, err)
            assert "truncated or damaged" in err or "is not a netCDF file" in err, err


def test_good_datasets_still_plot_and_analyze(files, tmp_path, capsys):
    for kind in ("good", "thinned"):
        src = tmp_path / f"{kind}.nc"
        shutil.copy(files[kind], src)
        assert main(["plot", str(src), "--time-index", "-1", "--fields"]) == 0
        assert main(["analyze", str(src)]) == 0
        assert (tmp_path / f"{kind}.png").is_file()
    assert main(["analyze", str(files["nofields"]), "--json"]) == 0


# ---------------------------------------------------------------------------------------
# sweep and bench

@st.composite
def sweep_case(draw):
    """``(sweep file text or None, base scene bytes, extra args, what)``."""
    base = SCENE.encode()
    good = {"name": '"sw"', "scene": '"base.toml"', "out": '"runs"'}
    grid = '[grid]\n"model.alpha" = [0.0, 0.1]\n'
    kind = draw(st.sampled_from(["unknown", "empty_grid", "not_list", "plot_kind", "plot_axis",
                                 "bad_point", "toml", "no_reduced", "workers", "base_missing",
                                 "base_latin1", "base_dir", "latin1", "dir", "missing"]))
    head = "".join(f"{k} = {v}\n" for k, v in good.items())
    extra = []
    text = head + grid
    if kind == "unknown":
        key = draw(st.from_regex(r"[a-z]{3,8}", fullmatch=True).filter(
            lambda k: k not in {"name", "scene", "out", "t_min", "set", "grid", "reduced",
                                "plot", "analysis"}))
        text = f"{key} = 1\n" + text
    elif kind == "empty_grid":
        text = head + "[grid]\n"
    elif kind == "not_list":
        text = head + '[grid]\n"model.alpha" = ' + draw(st.sampled_from(["0.1", "[]", '"a"'])) + "\n"
    elif kind == "plot_kind":
        text += '[[plot]]\nkind = "' + draw(st.sampled_from(["pie", "", "Phase"])) + '"\n'
    elif kind == "plot_axis":
        text += '[[plot]]\nkind = "curve"\nx = "model.zeta"\n'
    elif kind == "bad_point":       # one grid value makes an invalid scene
        text = head + '[grid]\n"cells.count" = [3, ' + str(draw(st.integers(-5, 0))) + "]\n"
    elif kind == "toml":
        text += draw(st.sampled_from(["[[", "x = ", "= 3", "a = [1,"]))
    elif kind == "no_reduced":
        extra = ["--reduced"]
    elif kind == "workers":
        extra = ["--workers", str(draw(st.integers(-3, 0)))]
    elif kind == "base_missing":
        text = text.replace('"base.toml"', '"nope.toml"')
    elif kind == "base_latin1":
        base = "[model]\nalpha = 0.1 # énergie\n".encode("latin-1")
    elif kind == "base_dir":
        text = text.replace('"base.toml"', '"."')
    elif kind in ("latin1", "dir", "missing"):
        text = None
    return text, base, extra, kind


def test_bad_sweeps_exit_2_with_one_line_before_any_run(tmp_path_factory):
    @settings(max_examples=40, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(case=sweep_case())
    def check(case):
        text, base, extra, kind = case
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            (tmp / "base.toml").write_bytes(base)
            sw = tmp / "sw.toml"
            if text is not None:
                sw.write_text(text)
            elif kind == "latin1":
                sw.write_bytes('name = "sérieux"\n'.encode("latin-1"))
            elif kind == "dir":
                sw.mkdir()
            before = _snapshot(tmp)
            rc, err = run_cli(["sweep", str(sw), "--out", str(tmp / "runs"), *extra])
            assert rc == 2, (kind, text, err)
            assert "Traceback" not in err and len(err.strip().splitlines()) == 1, (kind, err)
            assert _snapshot(tmp) == before and not (tmp / "runs").exists(), kind

    check()


@pytest.mark.parametrize("kind,needle", [
    ("latin1", "is not UTF-8 text (byte 0xe9"), ("dir", "is a directory, not a TOML file"),
    ("missing", "does not exist"), ("base_latin1", "base.toml' is not UTF-8 text"),
])
def test_sweep_file_probes_name_the_problem(tmp_path, capsys, kind, needle):
    (tmp_path / "base.toml").write_text(SCENE)
    sw = tmp_path / "sw.toml"
    if kind == "latin1":
        sw.write_bytes('name = "sérieux"\n'.encode("latin-1"))
    elif kind == "dir":
        sw.mkdir()
    elif kind == "base_latin1":
        (tmp_path / "base.toml").write_bytes("[model] # é\n".encode("latin-1"))
        sw.write_text('scene = "base.toml"\n[grid]\nseed = [1]\n')
    rc = main(["sweep", str(sw)])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    if kind == "base_latin1":
        assert "is not UTF-8 text" in err


@pytest.mark.parametrize("extra,needle", [
    (["--threads", "0"], "--threads must be at least 1, got 0"),
    (["--threads", "1", "-2"], "--threads must be at least 1, got -2"),
    (["--csv", "FOLDER"], "is a directory"),
    (["--csv", "NOWHERE/b.csv"], "does not exist"),
    (["--threads", "two"], "invalid int value"),
    (["--frobnicate"], "unrecognized arguments"),
])
def test_bench_refuses_bad_options_before_measuring(tmp_path, extra, needle):
    extra = [{"FOLDER": str(tmp_path), "NOWHERE/b.csv": str(tmp_path / "no" / "b.csv")}.get(a, a)
             for a in extra]
    before = _snapshot(tmp_path)
    rc, err = run_cli(["bench", "--quick", *extra])
    assert rc == 2 and needle in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert _snapshot(tmp_path) == before


@pytest.mark.parametrize("content,needle", [
    (b"[time]\ndt = 0.5 # \xe9t\xe9\n", "is not UTF-8 text (byte 0xe9 at offset 18)"),
    (None, "is a directory, not a TOML file"),
])
def test_scene_that_is_not_utf8_or_a_directory_gets_a_true_message(tmp_path, capsys, content,
                                                                   needle):
    scene = tmp_path / "s.toml"
    if content is None:
        scene.mkdir()
    else:
        scene.write_bytes(content)
    rc = main(["run", str(scene), "--out", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.nc").exists()
