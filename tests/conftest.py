import os

import numpy as np
import pytest

# FFTW wisdom goes to a throw-away cache so tests never depend on a user's cache.
os.environ.setdefault("SPECTRALCELLS_CACHE", os.path.join(os.path.dirname(__file__), ".cache"))

from spectralcells import scene as scene_mod  # noqa: E402
from spectralcells.grid import Grid  # noqa: E402


def make_scene(text="", **overrides):
    """A scene from TOML text plus dotted overrides, with quick test defaults."""
    base = {"numerics.planner": "estimate", "numerics.wisdom": False}
    base.update(overrides)
    return scene_mod.loads(text, base)


@pytest.fixture
def grid():
    return Grid((32.0, 24.0), 1.0, planner="estimate", wisdom=False)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
