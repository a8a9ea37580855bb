"""The one IMEX step gives the numbers of the two step paths it replaced: a few cases of
``validation/refactor_identity.py`` (the quickstart, box and windows, SBDF1 and SBDF2,
both formulations, the NumPy backend, the accuracy guard's doubled step) against the
committed reference written by the tree before the change (commit cc27c40), and the
stabiliser's cases against the reference of the two paths that first had it (0248527).
The script runs all scenes; this is its quick subset."""
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))

import refactor_identity as ri  # noqa: E402

RESULTS = ROOT / "validation" / "results"
CASES = ["quickstart/cell/sbdf1/box", "quickstart/cell/sbdf2/windows",
         "quickstart/local/sbdf2/box", "quickstart/local/sbdf1/windows",
         "quickstart/variant/numpy-sbdf2/box", "quickstart/doubling/sbdf2/box",
         "quickstart/variant/stabiliser-sbdf2/windows",
         "quickstart/variant/stabiliser-numpy-cnab2/box"]


@pytest.fixture(scope="module")
def reference():
    out = {}
    for name in ("refactor_identity_ref.npz", "refactor_identity_ref_stabiliser.npz"):
        with np.load(RESULTS / name) as f:
            out.update({k: f[k] for k in f.files})
    return out


@pytest.mark.parametrize("name", CASES)
def test_case_equals_the_reference_of_the_old_step(name, reference):
    case = {c[0]: c for c in ri.cases()}[name]
    got = ri.reduce(name, ri.run_case(*case[1:]), full=False)
    keys = [k.split("|", 1)[1] for k in reference if k.startswith(name + "|")]
    assert sorted(keys) == sorted(got)
    for key in keys:
        # the guard's estimate is a difference of two nearby fields: round-off on
        # another machine weighs more in it
        rtol = 1e-9 if key == "step_error" else 1e-12
        assert ri.rel_max(got[key], reference[f"{name}|{key}"]) <= rtol, key
