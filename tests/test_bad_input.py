"""Bad input: every invalid scene or command line exits 2 with one line naming the
problem, no traceback, and touches no existing file. Malformed scenes come from
hypothesis: a small valid scene plus one mutation that is invalid by construction."""
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import netCDF4
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spectralcells import scene as S
from conftest import run_cli
from spectralcells.cli import main

BASE = {
    "name": "bad", "seed": 1,
    "domain": {"size": [24, 24]},
    "time": {"dt": 0.5, "duration": 2, "output_interval": 1},
    "cells": {"count": 3, "relax": 0},
    "numerics": {"planner": "estimate", "wisdom": False},
}
SECTIONS = {"domain": S.Domain, "time": S.Time, "cells": S.Cells, "model": S.Model,
            "model.polarity": S.Polarity, "numerics": S.Numerics, "output": S.Output,
            "guards": S.Guards}
ENUMS = {"time.scheme": ["sbdf1", "sbdf2", "cnab2", "SBDF1", "SBDF2", "CNAB2", "Sbdf1"],
         "cells.init": ["random", "positions", "file"], "cells.profile": ["tanh", "sharp"],
         "model.velocity": ["cell", "local"],
         "model.polarity.mode": ["velocity", "shape", "brownian"],
         "numerics.adhesion": ["implicit", "explicit"],
         "numerics.advection": ["auto", "translate", "explicit"],
         "numerics.planner": ["estimate", "measure"],
         "numerics.dtype": ["float64", "float32"], "output.dtype": ["float32", "float64"]}
POSITIVE = ["time.dt", "time.output_interval", "domain.spacing", "cells.radius", "model.lam",
            "model.gamma", "model.xi"]
NON_NEGATIVE = ["model.kappa", "model.mu", "model.omega", "model.alpha",
                "model.polarity.J_pol", "model.polarity.D_pol", "cells.relax", "time.duration",
                "output.checkpoint_interval", "cells.min_distance", "time.max_displacement",
                "cells.relax_dt"]


def _typed_keys():
    from dataclasses import fields
    from typing import get_type_hints
    out = []
    for sec, cls in SECTIONS.items():
        hints = get_type_hints(cls)
        for f in fields(cls):
            tp = hints[f.name]
            if tp in (int, float, str, bool):
                out.append((f"{sec}.{f.name}", tp))
    return out


TYPED = _typed_keys()


def _wrong_value(tp):
    """Values that a key of type ``tp`` must reject."""
    table = st.dictionaries(st.sampled_from(["a", "b"]), st.integers(), min_size=1, max_size=2)
    text = st.text(min_size=0, max_size=6)
    if tp is bool:
        return st.one_of(st.integers(), st.floats(allow_nan=False), text, table)
    if tp is int:
        return st.one_of(st.booleans(), text, table,
                         st.floats(allow_nan=False, allow_infinity=False).filter(
                             lambda x: not float(x).is_integer()))
    if tp is float:
        return st.one_of(st.booleans(), text, table, st.lists(st.integers(), max_size=2))
    return st.one_of(st.integers(), st.floats(allow_nan=False), st.booleans(), table)


def _set(data, dotted, value):
    *path, key = dotted.split(".")
    node = data
    for p in path:
        node = node.setdefault(p, {})
    node[key] = value


@st.composite
def malformed(draw, files):
    """``(scene_text, extra_cli_args, what)``: BASE with one mutation."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    kind = draw(st.sampled_from(["unknown", "type", "enum", "positive", "negative",
                                 "radius", "count", "omega", "file", "toml", "set", "grid",
                                 "interval"]))
    extra = []
    if kind == "unknown":
        sec = draw(st.sampled_from(["", *SECTIONS]))
        known = set(S.Scene.__dataclass_fields__) if not sec else \
            set(SECTIONS[sec].__dataclass_fields__)
        key = draw(st.from_regex(r"[a-z][a-z_]{0,8}", fullmatch=True).filter(
            lambda k: k not in known and k != "name"))
        _set(data, f"{sec}.{key}" if sec else key, draw(st.integers()))
    elif kind == "type":
        key, tp = draw(st.sampled_from(TYPED))
        _set(data, key, draw(_wrong_value(tp)))
    elif kind == "enum":
        key = draw(st.sampled_from(sorted(ENUMS)))
        bad = draw(st.text(max_size=8).filter(lambda v: v not in ENUMS[key]
                                              and v.lower() not in ENUMS[key]))
        _set(data, key, bad)
    elif kind == "positive":
        _set(data, draw(st.sampled_from(POSITIVE)),
             draw(st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)))
    elif kind == "negative":
        _set(data, draw(st.sampled_from(NON_NEGATIVE)),
             draw(st.floats(max_value=-1e-9, min_value=-1e6)))
    elif kind == "radius":        # R too large for the 24 x 24 domain
        _set(data, "cells.radius", draw(st.floats(min_value=12.0, max_value=1e6)))
    elif kind == "count":         # more cells than random placement can fit
        _set(data, "cells.count", draw(st.integers(min_value=40, max_value=10 ** 4)))
    elif kind == "omega":         # adhesion stronger than the interface tension
        _set(data, "model.omega", draw(st.floats(min_value=0.055, max_value=1.0)))
    elif kind == "file":          # init = "file" from something that is not our output
        _set(data, "cells.init", "file")
        _set(data, "cells.file", str(files[draw(st.sampled_from(sorted(files)))]))
    elif kind == "interval":      # frames that never reach the final state (duration 2)
        _set(data, "time.output_interval", draw(st.sampled_from([1.5, 2.5, 3.0, 10.0])))
    elif kind == "grid":          # absurd resolution or time step
        key, value = draw(st.sampled_from([("domain.size", [1e12, 1e12]),
                                           ("domain.spacing", 1e-9), ("time.dt", 1e-300),
                                           ("domain.size", [4, 4])]))
        _set(data, key, value)
    if kind == "toml":
        text = S.to_toml(S.from_dict(data, name="bad")) + draw(
            st.sampled_from(["[[", "x = ", "[time]\ndt = 1\n", "= 3", "a = [1,", "'"]))
    else:
        text = _to_toml(data)
    if kind == "set":
        extra = ["--set", draw(st.sampled_from(["noequals", "=1", "time.dt=-1", "cells.count=0",
                                                "seed=-3", "name.x=1", "model.lam=0"]))]
    return text, extra, kind


def _to_toml(data):
    """Like ``scene.to_toml`` but for arbitrary (malformed) values."""
    import json

    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, float):
            return repr(v) if np.isfinite(v) else ("inf" if v > 0 else "-inf")
        if isinstance(v, dict):
            return "{" + ", ".join(f"{json.dumps(k)} = {val(x)}" for k, x in v.items()) + "}"
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return str(v)

    tables = []

    def body(prefix, d):
        out = []
        for k, v in d.items():
            dotted = f"{prefix}.{k}" if prefix else k
            if isinstance(v, dict) and dotted in SECTIONS:
                tables.append((dotted, v))          # a [section] of its own
            else:
                out.append(f"{json.dumps(k)} = {val(v)}")
        return out

    lines = body("", data)
    for name, d in tables:                          # grows while it is walked
        lines.append(f"[{name}]")
        lines.extend(body(name, d))
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("files")
    garbage = d / "garbage.nc"
    garbage.write_bytes(os.urandom(512))
    foreign = d / "foreign.nc"
    with netCDF4.Dataset(foreign, "w") as ds:
        ds.createDimension("t", 3)
        ds.createVariable("temperature", "f4", ("t",))[:] = [1, 2, 3]
    wrong = d / "wrong.nc"          # our layout, but 5 cells on 16 x 16
    with netCDF4.Dataset(wrong, "w") as ds:
        for n, k in (("time", None), ("cell", 5), ("y", 16), ("x", 16)):
            ds.createDimension(n, k)
        ds.createVariable("phi", "f4", ("time", "cell", "y", "x"))[0] = np.zeros((5, 16, 16))
        ds.createVariable("theta", "f8", ("time", "cell"))[0] = np.zeros(5)
    return {"missing": d / "missing.nc", "garbage": garbage, "foreign": foreign,
            "wrong": wrong, "folder": d}


def _snapshot(folder: Path):
    return {p: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*"))
            if p.is_file()}



def test_malformed_scenes_exit_2_with_one_line_and_touch_nothing(bad_files):
    @settings(max_examples=80, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(case=malformed(bad_files), existing=st.booleans())
    def check(case, existing):
        text, extra, kind = case
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            scene = tmp / "bad.toml"
            scene.write_text(text)
            out = tmp / "out.nc"
            args = ["run", str(scene), "--out", str(out), "--no-progress", "--no-png", *extra]
            if existing:                # an earlier output that --force would replace
                out.write_bytes(b"earlier results")
                args.append("--force")
            before = _snapshot(tmp)
            rc, err = run_cli(args)
            assert rc == 2, (kind, text, err)
            assert "Traceback" not in err
            lines = err.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("spectralcells"), err
            assert _snapshot(tmp) == before, f"{kind}: files changed"

    check()


@given(over=st.dictionaries(
    st.sampled_from([k for k, _ in S.flat_items(S.Scene())] + ["bogus", "model"]),
    st.one_of(st.integers(-10 ** 20, 10 ** 20), st.floats(), st.text(max_size=4), st.booleans(),
              st.lists(st.floats(-1e3, 1e3), max_size=3), st.just({}), st.just(1e-300),
              st.just(5e-324), st.just(1e300)),
    max_size=3))
@settings(max_examples=300, deadline=None, derandomize=True)
def test_loading_any_values_gives_a_scene_or_a_one_line_scene_error(over):
    try:
        s = S.loads("", over)
    except S.SceneError as exc:
        assert "\n" not in str(exc)
        return
    assert s.steps >= 0 and min(s.domain.shape) >= 8 and s.output_every >= 1


@pytest.mark.parametrize("args,needle", [
    (["run"], "scene"),
    (["run", "nope.toml"], "does not exist"),
    (["run", "SCENE", "--frobnicate"], "--frobnicate"),
    (["run", "SCENE", "--set", "time.dt"], "section.key=value"),
    (["run", "SCENE", "--resume"], "does not exist"),
    (["run", "SCENE", "--resume", "--force"], "exclude"),
    (["run", "SCENE", "--out", "FILE/x.nc"], "not a writable directory"),
    (["run", "SCENE", "--out", "FOLDER"], "is a directory"),
    (["launch", "SCENE"], "invalid choice"),
])
def test_bad_command_lines(tmp_path, args, needle):
    scene = tmp_path / "s.toml"
    scene.write_text(_to_toml(BASE))
    (tmp_path / "file").write_text("x")
    sub = {"SCENE": str(scene), "FILE/x.nc": str(tmp_path / "file" / "x.nc"),
           "FOLDER": str(tmp_path)}
    args = [sub.get(a, a) for a in args]
    before = _snapshot(tmp_path)
    cwd = os.getcwd()
    os.chdir(tmp_path)              # the default output out/bad.nc must not appear either
    try:
        rc, err = run_cli(args)
    finally:
        os.chdir(cwd)
    assert rc == 2 and needle in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 or "usage" in err
    assert _snapshot(tmp_path) == before


def test_scene_too_large_for_the_machine_is_refused_before_anything_runs(tmp_path, monkeypatch):
    from spectralcells import runner
    scene = tmp_path / "s.toml"
    scene.write_text(_to_toml(BASE))
    monkeypatch.setattr(runner, "_ARRAYS_PER_STEP", 10 ** 9)
    rc, err = run_cli(["run", str(scene), "--out", str(tmp_path / "o.nc")])
    assert rc == 2 and "GiB" in err and "reduce cells.count" in err
    assert not (tmp_path / "o.nc").exists()


@pytest.mark.parametrize("mutation", [
    {"cells": {"count": 3, "relax": 0, "radius": 30}},
    {"cells": {"count": 3, "relax": 0, "init": "file", "file": "FOREIGN"}},
])
def test_real_process_prints_no_traceback(bad_files, tmp_path, mutation):
    data = dict(BASE, **mutation)
    if data["cells"].get("file") == "FOREIGN":
        data["cells"]["file"] = str(bad_files["foreign"])
    scene = tmp_path / "s.toml"
    scene.write_text(_to_toml(data))
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).parents[1]))
    r = subprocess.run([sys.executable, "-m", "spectralcells", "run", str(scene), "--out",
                        str(tmp_path / "o.nc")], capture_output=True, text=True, env=env)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "cells." in r.stderr
    assert not (tmp_path / "o.nc").exists()
