"""examples/analysis.ipynb runs end to end on a short run made here, so it never rots."""
import os
from pathlib import Path

import numpy as np
import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

from conftest import make_scene  # noqa: E402

NOTEBOOK = Path(__file__).parents[1] / "examples" / "analysis.ipynb"


# the sweeps the notebook is run on: two keys (a phase diagram, like fig2c_shape) and
# one key with a seed list of one (a line, like omega_line, which once failed it)
SWEEPS = {"alpha_x_zeta": {"model.alpha": [0.0, 0.05], "model.zeta": [0.0, 0.02, 0.04]},
          "omega_line": {"model.omega": [0.0, 0.005, 0.01], "seed": [1]}}


def small_sweep(path, grid):
    """An observables.nc shaped like a sweep's over ``grid`` (no run behind it)."""
    import itertools

    from spectralcells.sweep import Sweep, combine

    sw = Sweep(name="nb", base_toml="", set={}, grid=grid, out=path.parent)
    results = []
    for values in itertools.product(*grid.values()):
        p = dict(zip(grid, values))
        a, z = p.get("model.alpha", 0.01), p.get("model.zeta", 0.06) + p.get("model.omega", 0)
        rate = 10 * z + a
        results.append({"status": "ran", "rearrangement_rate": rate, "deformation": 1 + z,
                        "speed": a + z, "vicsek": 0.1, "cells": 58, "wall": 1.0,
                        "state": "jammed" if rate * 233 / 58 < 0.15 else "liquid"})
    combine(sw, results).to_netcdf(path)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """One short run for both notebook executions."""
    from spectralcells.runner import run_scene

    scene = make_scene("", **{"domain.size": [30, 30], "cells.count": 14, "cells.relax": 10,
                              "time.dt": 0.5, "time.duration": 30, "time.output_interval": 2,
                              "model.zeta": 0.04, "model.alpha": 0.02})
    run = tmp_path_factory.mktemp("nbrun") / "run.nc"
    run_scene(scene, run, force=True, progress=False, png=False, quiet=True)
    return run


@pytest.mark.parametrize("sweep_name", SWEEPS)
def test_notebook_executes(sweep_name, short_run, tmp_path, monkeypatch):
    sweep = tmp_path / "observables.nc"
    small_sweep(sweep, SWEEPS[sweep_name])
    monkeypatch.setenv("SPECTRALCELLS_NB_RUN", str(short_run))
    monkeypatch.setenv("SPECTRALCELLS_NB_SWEEP", str(sweep))
    monkeypatch.setenv("SPECTRALCELLS_NB_TMIN", "6")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOK.parent)}})
    client.execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "rearrangement_rate" in text and "vicsek" in text
    figure = "phase.png" if sweep_name == "alpha_x_zeta" else "curves.png"
    assert (tmp_path / figure).stat().st_size > 0
    assert np.isfinite(float(text.split("speed")[1].split()[0]))
