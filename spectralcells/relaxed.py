"""Passive relaxations shared between the runs of a sweep.

The paper's protocol relaxes the placed cells passively (``alpha = zeta = 0``, no
polarity) for 2000 time units before each run. That relaxation depends on the seed,
the layer and the numerics, and not on the activity a sweep varies: every point of an
``alpha`` or ``zeta`` line relaxes one seed's layer to the same state, bit for bit.
:func:`load` and :func:`save` keep the relaxed state of a scene in a directory (a
sweep's ``relaxed/``, beside its run directory), under a key that holds everything the
relaxation reads: the scene with the keys it ignores reset (:func:`relaxation_scene`),
the initial file's bytes for ``cells.init = "file"``, and a digest of the package's
source (all of it but the modules no relaxation runs: the analysis, the plots, the
sweeps' bookkeeping), so that a changed kernel never reuses a state the old one
computed, while a changed plot or sweep keeps them. A run
that finds its key continues from the stored state exactly as from its own relaxation.

Entries are small against a run's output (the spectra of one state: 2 MB for the
paper's layer on windows of 32, 4.5 MB on windows of 48, 44 MB on the whole box at half
its spacing in single precision) and are written atomically (a file renamed into place), so two workers that relax the same
layer at once both write the same bytes and a reader never sees half an entry.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import scene as scene_mod


def relaxation_scene(scene):
    """What the relaxation of ``scene`` reads: :meth:`Scene.relaxation_scene` (its
    ``time.dt`` the relaxation's step) with the keys that cannot change it reset: the
    activity and the polarity (the relaxation is passive and draws no noise), the run's
    length and output, the guards (they stop a relaxation, never alter it) and the name."""
    r = scene.relaxation_scene()
    return replace(
        r, name="", model=replace(r.model, alpha=0.0, zeta=0.0,
                                  polarity=scene_mod.Polarity()),
        time=replace(r.time, duration=0.0, output_interval=r.time.dt),
        cells=replace(r.cells, relax_dt=0.0), output=scene_mod.Output(),
        guards=scene_mod.Guards())


# modules that never run while a layer relaxes, so that editing them (the analysis of a
# sweep, its plots, the sweep's own bookkeeping) keeps the states kept so far; every
# other module of the package is in the digest, this one too (it reads the states).
# tests/test_scene.py::test_no_module_left_out_of_the_digest_runs_in_a_relaxation
# traces relaxations (both formulations, windows and the whole box, a checkpoint
# resumed) and fails if one of these executes there.
NOT_IN_RELAXATION = ("__main__", "analysis", "bench", "cli", "contacts", "datasets",
                     "ncattrs", "outputlock", "plotting", "sweep")


def digested_files() -> list[Path]:
    """The package's source files the digest reads, in name order."""
    return [f for f in sorted(Path(__file__).parent.glob("*.py"))
            if f.stem not in NOT_IN_RELAXATION]


def _digest_files() -> str:
    h = hashlib.sha256()
    for f in digested_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


# read when this module is imported, with spectralcells.simulation and the numerical
# modules it imports, not when a relaxation ends: a source edited while a long run goes
# on is not the code that run computed with
_SOURCE_DIGEST = _digest_files()


def source_digest() -> str:
    """sha256 of the package's Python source that a relaxation runs
    (:func:`digested_files`), file by file in name order, as it was when the package's
    numerics were imported."""
    return _SOURCE_DIGEST


def key(scene) -> str:
    """The entry's name: a digest of :func:`relaxation_scene` as TOML, the initial
    file's contents where the cells start from one, and :func:`source_digest`."""
    h = hashlib.sha256(scene_mod.to_toml(relaxation_scene(scene)).encode())
    if scene.cells.init == "file":
        h.update(Path(scene.cells.file).read_bytes())
    h.update(source_digest().encode())
    return h.hexdigest()[:32]


def _path(directory, scene) -> Path:
    return Path(directory) / f"{key(scene)}.npz"


def has(directory, scene) -> bool:
    """Whether ``directory`` holds an entry for ``scene``'s relaxation (readable or not:
    :func:`load` says)."""
    return _path(directory, scene).is_file()


def load(directory, scene):
    """``(phih, origin)`` at the end of ``scene``'s relaxation if ``directory`` holds
    it (``origin`` ``None`` on the whole box), else ``None``."""
    path = _path(directory, scene)
    if not path.is_file():
        return None
    try:
        with np.load(path) as z:
            return z["phih"], (z["origin"] if "origin" in z.files else None)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None        # unreadable: the run relaxes again and writes it anew


def save(directory, scene, phih, origin) -> Path:
    """Keep the relaxed ``(phih, origin)`` of ``scene`` in ``directory``, with the
    scene it answers for beside it (``KEY.toml``, to read what an entry is)."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    path = _path(d, scene)
    arrays = {"phih": phih} if origin is None else {"phih": phih, "origin": origin}
    fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.chmod(tmp, 0o644)      # as any other output (mkstemp's file is the owner's)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    path.with_suffix(".toml").write_text(scene_mod.to_toml(relaxation_scene(scene)))
    return path
