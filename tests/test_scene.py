"""Scenes: TOML loading, overrides, validation messages that name the key."""
import numpy as np
import pytest

from spectralcells import scene as S
from spectralcells.scene import SceneError


def test_defaults_are_the_papers_parameters():
    s = S.loads("")
    m = s.model
    assert (s.cells.count, s.cells.radius, s.domain.size) == (233, 4.0, (108.0, 108.0))
    assert (m.lam, m.gamma, m.kappa, m.mu, m.xi) == (1.5, 0.055, 0.4, 6.0, 1.0)
    assert (m.polarity.D_pol, m.omega, m.polarity.J_pol) == (0.005, 0.005, 0.1)
    # the paper's packing fraction: N pi R^2 = L^2
    assert s.cells.count * np.pi * 16 / (108 * 108) == pytest.approx(1.0, abs=0.01)


def test_overrides_parse_values_as_toml_and_bare_strings():
    s = S.loads("[model]\nalpha = 0.01\n", ["model.alpha=0.2", "model.polarity.mode=velocity",
                                           "time.scheme=SBDF2", "seed=5", "domain.size=[64, 32]"])
    assert s.model.alpha == 0.2
    assert s.model.polarity.mode == "velocity"
    assert s.seed == 5 and s.domain.size == (64.0, 32.0) and s.domain.shape == (32, 64)
    assert s.time.scheme == "SBDF2"   # schemes are case-insensitive
    from spectralcells.timestepping import get_scheme
    assert get_scheme(s.time.scheme).name == "sbdf2"


def test_resolved_scene_round_trips_through_toml():
    s = S.loads("", {"model.zeta": 0.03, "cells.init": "positions", "cells.count": 2,
                     "cells.positions": [[1.0, 2.0], [5.0, 6.0]], "cells.radii": [2.0, 3.0],
                     "output.fields": False})
    again = S.loads(S.to_toml(s))
    assert again == s


@pytest.mark.parametrize("text,key", [
    ("[model]\nalpah = 0.1\n", "model.alpah"),
    ("[model]\nalpha = 'big'\n", "model.alpha"),
    ("[time]\ndt = -0.1\n", "time.dt"),
    ("[time]\ndt = 0\n", "time.dt"),
    ("[time]\ndt = 0.3\noutput_interval = 1\n", "time.output_interval"),
    ("[time]\nscheme = 'rk4'\n", "time.scheme"),
    ("[cells]\nradius = 60\n", "cells.radius"),
    ("[cells]\ncount = 2.5\n", "cells.count"),
    ("[model]\nvelocity = 'fast'\n", "model.velocity"),
    ("[model.polarity]\nmode = 'random'\n", "model.polarity.mode"),
    ("[model]\nomega = 0.1\n", "model.omega"),
    ("[domain]\nsize = [10, 10]\nspacing = 0.3\n", "domain.size"),
    ("wat = 1\n", "wat"),
    ("[numerics]\nadvection = 'translate'\n[model]\nvelocity = 'local'\n", "numerics.advection"),
    ("[cells]\ninit = 'positions'\ncount = 2\npositions = [[1, 2]]\n", "cells.positions"),
    ("[time]\nmax_displacement = 0.4\n", "time.max_displacement"),     # rigid cells translate exactly
    ("[time]\nmax_displacement = -1\n[model]\nvelocity = 'local'\n", "time.max_displacement"),
    ("[cells]\nrelax = 10\nrelax_dt = 3\n", "cells.relax_dt"),   # 10 is no multiple of 3
    ("[cells]\nrelax_dt = -1\n", "cells.relax_dt"),
])
def test_invalid_scenes_are_rejected_naming_the_key(text, key):
    with pytest.raises(SceneError) as exc:
        S.loads(text)
    assert key in str(exc.value)
    assert "\n" not in str(exc.value)


def test_the_relaxation_takes_its_own_step_where_relax_dt_sets_it():
    s = S.loads("[time]\ndt = 0.25\n[cells]\nrelax = 100\nrelax_dt = 1\n")
    assert s.relax_steps == 100 and s.steps == 120000
    r = s.relaxation_scene()
    assert r.time.dt == 1.0 and r.relax_steps == 100 and r.model == s.model
    plain = S.loads("[time]\ndt = 0.25\n[cells]\nrelax = 100\n")
    assert plain.relax_steps == 400 and plain.relaxation_scene() is plain


def test_too_many_cells_give_a_clear_error():
    from spectralcells.simulation import initial_state
    s = S.loads("[domain]\nsize = [20, 20]\n[cells]\ncount = 40\nrelax = 0\n")
    with pytest.raises(SceneError, match="cannot place 40 cells"):
        initial_state(s)


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        S.load(tmp_path / "nope.toml")


def test_a_relaxed_state_is_keyed_by_what_the_relaxation_reads(monkeypatch):
    from spectralcells import relaxed

    base = S.loads("[cells]\nrelax = 10\n[time]\ndt = 0.5\n")
    same = [{"model.alpha": 0.1, "model.zeta": 0.04, "model.polarity.mode": "velocity",
             "model.polarity.D_pol": 0.3, "time.duration": 50, "name": "other",
             "guards.area_min": 0.01, "output.checkpoint_interval": 7,
             "time.output_interval": 5}]
    differ = [{"seed": 2}, {"model.omega": 0.01}, {"numerics.window": 32},
              {"cells.relax": 20}, {"time.dt": 0.25}, {"numerics.dtype": "float32"},
              {"time.scheme": "sbdf2"}]
    k = relaxed.key(base)
    for ov in same:
        assert relaxed.key(S.loads("[cells]\nrelax = 10\n[time]\ndt = 0.5\n", ov)) == k
    for ov in differ:
        assert relaxed.key(S.loads("[cells]\nrelax = 10\n[time]\ndt = 0.5\n", ov)) != k, ov
    # the same relaxation step by either key: the same relaxation
    assert relaxed.key(S.loads("[cells]\nrelax = 10\nrelax_dt = 0.5\n[time]\ndt = 0.25\n"
                               "duration = 100\noutput_interval = 0.5\n")) == k
    monkeypatch.setattr(relaxed, "source_digest", lambda: "changed kernels")
    assert relaxed.key(base) != k


@pytest.mark.parametrize("velocity", ["cell", "local"])
@pytest.mark.parametrize("window", [0, 16])
def test_no_module_left_out_of_the_digest_runs_in_a_relaxation(tmp_path, monkeypatch,
                                                               velocity, window):
    """The relaxed states' key digests the package's source but for the modules that
    never run in a relaxation (``relaxed.NOT_IN_RELAXATION``): trace every Python call
    of relaxations run as a sweep runs them (guards, checkpoints, a kept state written
    and read again, a relaxation stopped and resumed from its checkpoint) and fail if
    one of those modules executes there."""
    import sys
    from pathlib import Path

    from conftest import TINY
    from spectralcells import relaxed, runner, simulation
    from spectralcells.checkpoint import RunInterrupted

    package = Path(relaxed.__file__).parent
    ran = set()

    def profile(frame, event, arg):
        if event == "call":
            f = Path(frame.f_code.co_filename)
            if f.parent == package:
                ran.add(f.stem)

    traced = simulation.initial_state

    def initial_state(*args, **kw):
        sys.setprofile(profile)
        try:
            return traced(*args, **kw)
        finally:
            sys.setprofile(None)

    monkeypatch.setattr(simulation, "initial_state", initial_state)
    scene = S.loads(TINY, {"cells.relax": 15.0, "cells.radius": 3.0, "time.duration": 1.0,
                           "model.velocity": velocity, "numerics.window": float(window),
                           "output.checkpoint_interval": 2.0, "guards.every": 2})
    keep = tmp_path / "relaxed"
    stop = tmp_path / "STOP"
    stop.touch()               # stops the first relaxation at its tenth step
    with pytest.raises(RunInterrupted):
        runner.run_scene(scene, tmp_path / "a.nc", force=True, progress=False, png=False,
                         quiet=True, relaxed=keep, stop_file=stop)
    stop.unlink()
    runner.run_scene(scene, tmp_path / "a.nc", resume=True, progress=False, png=False,
                     quiet=True, relaxed=keep, stop_file=stop)
    runner.run_scene(scene, tmp_path / "b.nc", force=True, progress=False, png=False,
                     quiet=True, relaxed=keep)          # reads the kept state
    assert len(list(keep.glob("*.npz"))) == 1
    assert {"simulation", "model", "relaxed", "guards", "checkpoint"} <= ran
    assert not ran & set(relaxed.NOT_IN_RELAXATION), ran & set(relaxed.NOT_IN_RELAXATION)
    assert [f.stem for f in relaxed.digested_files()] == sorted(
        f.stem for f in package.glob("*.py") if f.stem not in relaxed.NOT_IN_RELAXATION)
