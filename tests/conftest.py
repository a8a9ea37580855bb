import os

import numpy as np
import pytest

# FFTW wisdom goes to a throw-away cache so tests never depend on a user's cache.
os.environ.setdefault("SPECTRALCELLS_CACHE", os.path.join(os.path.dirname(__file__), ".cache"))

from spectralcells import scene as scene_mod  # noqa: E402
from spectralcells.grid import Grid  # noqa: E402
from spectralcells.simulation import Simulation  # noqa: E402

# ---------------------------------------------------------------------------------------
# The `slow` marker: `make test` runs everything (CI), `make test-fast` skips these
# (`pytest -m "not slow"`). Slow are the tests that start real processes (a CLI run in a
# subprocess, a Dask cluster, a notebook kernel), the finite-difference reference, and
# the few others that take seconds (measured with `pytest --durations=25`).

SLOW_MODULES = {
    "test_validation.py",   # the finite-difference reference against the solver
    "test_notebook.py",     # executes examples/analysis.ipynb in a kernel
}
SLOW_TESTS = {
    "test_reliability.py": {
        "test_sigkill_then_resume_is_bit_identical",                    # subprocess
        "test_sigterm_writes_checkpoint_exits_143_and_resumes",         # subprocess
        "test_sigkill_during_relaxation_then_resume_is_bit_identical",  # subprocess
        "test_sigterm_during_relaxation_checkpoints_and_resumes",       # subprocess
        "test_single_cell_spike_at_too_large_dt_stops_the_run",         # ~8 s
    },
    "test_bad_input.py": {
        "test_real_process_prints_no_traceback",                        # subprocess
        "test_malformed_scenes_exit_2_with_one_line_and_touch_nothing",  # 80 examples
    },
    "test_output.py": {"test_module_entry_point_and_user_errors"},      # subprocess
    "test_sweep.py": {"test_two_point_sweep_on_a_local_cluster_and_restart"},  # Dask cluster
    "test_bench.py": {"test_timed_steps_leave_the_run_bit_identical"},  # ~6 s
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = item.path.name
        name = getattr(item, "originalname", item.name)
        if module in SLOW_MODULES or name in SLOW_TESTS.get(module, ()):
            item.add_marker(pytest.mark.slow)


# ---------------------------------------------------------------------------------------
# helpers shared by several test modules (plain functions, imported with
# `from conftest import ...`, because module-level helpers call them too)

def make_scene(text="", **overrides):
    """A scene from TOML text plus dotted overrides, with quick test defaults."""
    base = {"numerics.planner": "estimate", "numerics.wisdom": False}
    base.update(overrides)
    return scene_mod.loads(text, base)


def local_cells_scene(count, **overrides):
    """Up to three cells of radius 4 on a 32-square box in the local formulation
    (``alpha = 0.05``, ``xi = 2``, ``zeta = 0.02``), the first centred on the grid point
    (16, 16); 2 time units with a frame, ``phi`` included, every time unit."""
    positions = [[16.0, 16.0], [8.5, 9.0], [23.0, 8.0]][:count]
    return make_scene(f"""
[domain]
size = [32, 32]
[time]
dt = 0.5
duration = 2
output_interval = 1
[cells]
count = {count}
init = "positions"
positions = {positions}
radii = {[4.0] * count}
relax = 0
[model]
velocity = "local"
alpha = 0.05
xi = 2.0
zeta = 0.02
[output]
fields = true
""", **overrides)


def assert_close(a, b, rtol=1e-12):
    """Agreement to round-off relative to the size of the reference ``b``."""
    a, b = np.asarray(a), np.asarray(b)
    scale = max(np.abs(b).max(), 1e-300)
    assert np.abs(a - b).max() <= rtol * scale, (np.abs(a - b).max(), scale)


class Stopped(Exception):
    """Raised by :class:`StopAt`: a run cut off in-process, as a kill would."""


class StopAt:
    """An observer that raises :class:`Stopped` at step ``step`` (an interrupted run)."""

    every = 1

    def __init__(self, step):
        self.step = step

    def start(self, *a):
        pass

    def finish(self, *a):
        pass

    def __call__(self, frame):
        if frame.step == self.step:
            raise Stopped


def run_from(scene, phi, theta, steps=None, seed=0):
    """Run ``scene`` from the fields ``phi`` ``(cell, y, x)`` and polarity angles
    ``theta`` for ``steps`` steps (default: the scene's), with the noise generator
    seeded by ``seed``; returns ``(simulation, final state)``."""
    sim = Simulation(scene)
    st = sim.state_from_fields(phi, theta, np.random.default_rng(seed))
    st = sim.run(st, scene.steps if steps is None else steps)
    return sim, st


@pytest.fixture
def grid():
    return Grid((32.0, 24.0), 1.0, planner="estimate", wisdom=False)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


def run_cli(args):
    """``(exit status, stderr)`` of ``spectralcells ARGS`` run in this process
    (argparse's own exits included)."""
    import contextlib
    import io

    from spectralcells.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(args)
        except SystemExit as exc:       # argparse errors
            rc = exc.code
    return rc, err.getvalue()


#: three cells on a 24 x 24 box, five frames (t = 0, 0.5, ..., 2), quick plans
TINY = """
name = "tiny"
seed = 1
[domain]
size = [24, 24]
[time]
dt = 0.5
duration = 2
output_interval = 0.5
[cells]
count = 3
relax = 0
[numerics]
planner = "estimate"
wisdom = false
"""
