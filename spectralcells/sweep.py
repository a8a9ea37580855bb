"""Parameter sweeps on Dask distributed: ``spectralcells sweep SWEEP.toml``.

A sweep file names a base scene, a grid of dotted scene keys, and how to analyse and
plot the runs::

    name = "fig2c_shape"
    scene = "../quickstart.toml"    # optional base scene file, relative to this file
    base = "fig2c_local.toml"       # optional: that sweep file's [set] (and scene), which
                                    # this file's [set] overrides
    grow_windows = true             # optional: a run that outgrows its per-cell windows
                                    # goes on from its checkpoint on larger ones
    out = "out/sweeps/fig2c_shape"  # run directory (default out/sweeps/NAME)
    t_min = 10000                   # analysis drops t < t_min (the transient)
    csv = "../results/fig2c_shape.csv"  # one row per finished run (default OUT/NAME.csv),
                                    # relative to this file; rewritten as runs finish

    [set]                           # overrides of the base scene for every run
    "cells.count" = 233
    "model.omega" = 0.005

    [grid]                          # one run per combination; any scene keys
    "model.alpha" = [0.0, 0.05, 0.1]
    "model.zeta" = [0.0, 0.02, 0.04]
    seed = [1, 2]

    [[where]]                       # overrides of the runs whose grid values match
    match = {"model.zeta" = [0.04]} # (each key a grid key, a list of its values)
    set = {"numerics.window" = 48}  # applied after [set], before the grid point

    [reduced]                       # --reduced: a cheaper version (same layout)
    t_min = 100
    set = {"time.duration" = 400}
    grid = {"model.alpha" = [0.0, 0.1]}

    [[plot]]                        # figures drawn from the combined dataset
    kind = "phase"                  # state label over x, y (Fig. 2c,d)
    x = "model.alpha"
    y = "model.zeta"

    [[plot]]
    kind = "curve"                  # observables against x, one line per hue
    x = "model.zeta"
    y = ["rearrangement_rate", "deformation"]
    hue = "model.polarity.mode"

Each run writes ``OUT/<key=value_...>.nc``; it is written under a ``.part.nc`` name and
renamed when complete, so a sweep that is stopped and started again reruns only the
runs that had not finished, continuing each from its checkpoint (a run that diverged leaves a ``.failed`` note and is not
retried unless ``--retry-failed``; one that outgrew its per-cell windows is then resumed
from its last checkpoint once a ``[[where]]`` gives it larger ones). The observables of all runs are combined into
``OUT/observables.nc``, one dimension per grid key (named by the key's last part:
``alpha``, ``zeta``, ``mode``, ``seed``), and the figures into ``OUT/*.png``.

The passive relaxation before each run depends on the seed and the layer, not on the
activity a sweep varies: the first run of a seed keeps its relaxed state in
``OUT/../relaxed/`` (shared by the sweeps beside it) and the runs after it, of this
sweep or another, start from that state instead of relaxing again, bit for bit the same
run (:mod:`spectralcells.relaxed`). The workers take interrupted runs first, then
one run of each relaxation, then the rest (:func:`submission_order`), so that runs that
would relax alike do not start at once.

Runs execute on a Dask ``LocalCluster`` (``--workers`` processes of one thread each)
or on a running cluster (``--scheduler tcp://HOST:PORT``); each run is one task that
runs the scene and analyses its output where it ran.
"""
from __future__ import annotations

import itertools
import json
import time as _time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._toml import tomllib
from .analysis import STATE_CODES  # noqa: F401  (the codes live with the labels)
from .checkpoint import StopOnSignal
from .scene import SceneError

PLOT_KINDS = ("phase", "curve")
OBSERVABLES = ("rearrangement_rate", "rearrangement_rate_per_cell", "deformation", "speed",
               "vicsek")


@dataclass(frozen=True)
class Sweep:
    """A parsed sweep file: the base scene (TOML text), overrides, grid and plots."""

    name: str
    base_toml: str
    set: dict[str, Any]
    grid: dict[str, list]
    out: Path
    t_min: float | None = None
    analysis: dict[str, Any] = field(default_factory=dict)
    plots: tuple[dict, ...] = ()
    csv: Path | None = None
    where: tuple[dict, ...] = ()
    grow_windows: bool = False

    @property
    def dims(self) -> dict[str, str]:
        """Grid key -> dimension name (the key's last part, the full key with ``_`` on a
        clash)."""
        last = [k.split(".")[-1] for k in self.grid]
        return {k: (s if last.count(s) == 1 else k.replace(".", "_"))
                for k, s in zip(self.grid, last)}

    def points(self) -> list[dict[str, Any]]:
        keys = list(self.grid)
        return [dict(zip(keys, vals)) for vals in itertools.product(*self.grid.values())]

    def overrides(self, point: dict[str, Any]) -> dict[str, Any]:
        """The scene overrides of one run: ``[set]``, then the ``set`` of every
        ``[[where]]`` whose ``match`` the point meets (in the file's order), then the
        point itself."""
        out = dict(self.set)
        for w in self.where:
            if all(any(same_value(point[k], v) for v in vs) for k, vs in w["match"].items()):
                out.update(w["set"])
        out.update(point)
        return out

    @property
    def where_keys(self) -> list[str]:
        """The keys some ``[[where]]`` sets, and ``numerics.window`` where the windows
        may grow (``grow_windows``): the results table gets a column for each, the
        value each run ran with."""
        keys = [k for w in self.where for k in w["set"]]
        return list(dict.fromkeys(keys + (["numerics.window"] if self.grow_windows else [])))

    def scene(self, point: dict[str, Any]):
        from . import scene as scene_mod

        return scene_mod.loads(self.base_toml, self.overrides(point), name=self.name)

    def run_path(self, point: dict[str, Any]) -> Path:
        dims = self.dims
        parts = [f"{dims[k]}={_fmt(v)}" for k, v in point.items()]
        return self.out / ("_".join(parts) + ".nc")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    return str(v).replace("/", "-").replace(" ", "")


def load(path, reduced: bool = False, out: str | None = None) -> Sweep:
    """Read a sweep file; ``reduced`` applies its ``[reduced]`` table. Every scene of the
    grid is built and validated here, so a bad key stops the sweep before any run."""
    from .scene import check_output_interval, read_text

    path = Path(path)
    text = read_text(path, "sweep file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"sweep file {str(path)!r} is not valid TOML: {exc}") from None
    known = {"name", "scene", "out", "t_min", "set", "grid", "reduced", "plot", "analysis",
             "csv", "where", "base", "grow_windows"}
    for key in data:
        if key not in known:
            raise SceneError(f"sweep file {path}: unknown key {key!r} "
                             f"(known: {', '.join(sorted(known))})")
    name = data.get("name", path.stem)
    _, scene_file = based_on(path, data)
    base = ""
    if scene_file is not None:
        sp, where_from = scene_file
        if not sp.exists():
            raise SceneError(f"sweep file {where_from}: scene {sp.name!r} not found "
                             f"(looked for {sp}; the path is relative to the sweep file)")
        base = read_text(sp, f"sweep file {where_from}: scene")
    sets = resolved_set(path, data)
    grid = dict(data.get("grid", {}))
    t_min = data.get("t_min")
    analysis = dict(data.get("analysis", {}))
    if reduced:
        red = data.get("reduced")
        if red is None:
            raise SceneError(f"sweep file {path} has no [reduced] table: run without --reduced")
        sets.update(red.get("set", {}))
        grid.update(red.get("grid", {}))
        t_min = red.get("t_min", t_min)
        analysis.update(red.get("analysis", {}))
        name = red.get("name", f"{name}_reduced")
        data.pop("csv", None)    # the full-size results file is not the reduced one's
    if not grid:
        raise SceneError(f"sweep file {path}: [grid] is empty: give at least one key with "
                         "a list of values, e.g. \"model.alpha\" = [0.0, 0.1]")
    for k, v in grid.items():
        if not isinstance(v, list) or not v:
            raise SceneError(f"sweep file {path}: grid key {k!r} must be a non-empty list, "
                             f"got {v!r}")
    where = tuple(_where(path, data.get("where", []), grid))
    plots = tuple(data.get("plot", ()))
    for p in plots:
        if p.get("kind") not in PLOT_KINDS:
            raise SceneError(f"sweep file {path}: plot kind {p.get('kind')!r} is not one of "
                             f"{', '.join(PLOT_KINDS)}")
        for axis in ("x", "y", "hue") if p["kind"] == "phase" else ("x", "hue"):
            if axis in p and p[axis] not in grid:
                raise SceneError(f"sweep file {path}: plot {axis} = {p[axis]!r} is not a "
                                 f"grid key ({', '.join(grid)})")
    outdir = Path(out or data.get("out") or Path("out") / "sweeps" / name)
    csv = (path.parent / data["csv"]) if "csv" in data else outdir / f"{name}.csv"
    grow = data.get("grow_windows", False)
    if not isinstance(grow, bool):
        raise SceneError(f"sweep file {path}: grow_windows must be true or false, got {grow!r}")
    sw = Sweep(name=name, base_toml=base, set=sets, grid=grid, out=outdir, t_min=t_min,
               analysis=analysis, plots=plots, csv=csv, where=where, grow_windows=grow)
    for point in sw.points():   # fail early, with the scene's own message
        try:
            check_output_interval(sw.scene(point))
        except SceneError as exc:
            raise SceneError(f"sweep {name}, run {point}: {exc}") from None
    return sw


def resolved_set(path: Path, data: dict) -> dict:
    """The ``[set]`` of the sweep file at ``path`` (parsed: ``data``) over what its
    ``base`` gives it: every run's settings before ``[[where]]`` and the grid."""
    return {**based_on(Path(path), data)[0], **data.get("set", {})}


def based_on(path: Path, data: dict, seen=()) -> tuple[dict, tuple | None]:
    """What a sweep file takes from the sweep file its ``base`` names (relative to it):
    ``(set, scene)``, that file's ``[set]`` (over its own base's, and so on) and its
    ``scene`` where this file names none, as ``(resolved path, the file naming it)``.
    Only those: each file keeps its own grid, ``[[where]]``, plots and results. A
    missing file or a circle of bases is a :class:`SceneError`."""
    from .scene import read_text

    scene = None
    if "scene" in data:
        scene = ((path.parent / str(data["scene"])).resolve(), path)
    if "base" not in data:
        return {}, scene
    other = (path.parent / str(data["base"])).resolve()
    if other in seen or other == path.resolve():
        raise SceneError(f"sweep file {path}: base {data['base']!r} leads back to itself")
    if not other.exists():
        raise SceneError(f"sweep file {path}: base {data['base']!r} not found (looked for "
                         f"{other}; the path is relative to the sweep file)")
    try:
        parent = tomllib.loads(read_text(other, f"sweep file {path}: base"))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"sweep file {other} (the base of {path}) is not valid TOML: "
                         f"{exc}") from None
    sets, parent_scene = based_on(other, parent, seen + (path.resolve(),))
    return {**sets, **parent.get("set", {})}, scene or parent_scene


def _where(path, clauses, grid) -> list[dict]:
    """The ``[[where]]`` tables, checked: each a ``match`` of grid keys to lists of their
    values and a ``set`` of scene overrides that does not set a grid key."""
    if not isinstance(clauses, list):
        raise SceneError(f"sweep file {path}: 'where' must be an array of tables "
                         "([[where]] with match = {...} and set = {...})")
    out = []
    for n, w in enumerate(clauses, 1):
        what = f"sweep file {path}: [[where]] number {n}"
        if not isinstance(w, dict) or set(w) != {"match", "set"} \
                or not isinstance(w["match"], dict) or not isinstance(w["set"], dict) \
                or not w["match"] or not w["set"]:
            raise SceneError(f"{what} needs exactly a non-empty match = {{...}} and "
                             "set = {...}")
        match = {}
        for k, vs in w["match"].items():
            if k not in grid:
                raise SceneError(f"{what}: match key {k!r} is not a grid key "
                                 f"({', '.join(grid)})")
            vs = vs if isinstance(vs, list) else [vs]
            stray = [v for v in vs if not any(same_value(v, g) for g in grid[k])]
            if stray:
                raise SceneError(f"{what}: {k} = {stray!r} is not in the grid's "
                                 f"{grid[k]!r}")
            match[k] = vs
        clash = [k for k in w["set"] if k in grid]
        if clash:
            raise SceneError(f"{what}: set {clash!r}: a grid key is set by the grid")
        out.append({"match": match, "set": dict(w["set"])})
    return out


# ----------------------------------------------------------------------------------------
# one run (a Dask task)

def relaxed_dir(path) -> Path:
    """Where the run at ``path`` keeps and finds its relaxed state: ``relaxed/`` beside
    its sweep's run directory, shared by the sweeps there (:mod:`spectralcells.relaxed`)."""
    return Path(path).parent.parent / "relaxed"


def run_point(scene_toml: str, overrides: dict, path: str, t_min, analysis: dict,
              retry_failed: bool = False, grow: bool = False) -> dict:
    """:func:`_run_point` holding the lock of the point's output (one writer per output,
    :mod:`spectralcells.outputlock`): a point being written by another process raises
    :class:`spectralcells.outputlock.OutputBusy`."""
    from .outputlock import OutputLock

    with OutputLock(path):
        return _run_point(scene_toml, overrides, path, t_min, analysis, retry_failed, grow)


def _run_point(scene_toml: str, overrides: dict, path: str, t_min, analysis: dict,
               retry_failed: bool = False, grow: bool = False) -> dict:
    """Run one scene unless its output is complete, then analyse it. Runs on a worker.

    An interrupted run (a checkpoint, with the ``.part.nc`` it follows unless it was
    stopped in its relaxation) is resumed from the checkpoint. Returns the observables
    of :func:`spectralcells.analysis.summary` plus ``status`` (``ran``, ``resumed``,
    ``done`` (found complete), ``failed``) and ``wall`` seconds: a resumed run's earlier
    legs too, as far as its checkpoint records them (its last checkpoint's time; none
    before checkpoints recorded it).

    ``grow`` (the sweep's ``grow_windows``): a run the ``window`` check stops goes on
    from its last checkpoint on the windows the check asks for
    (:func:`spectralcells.guards.larger_window`), as often as it outgrows them, and a
    run stopped on grown windows resumes on those; ``where`` then records the windows it
    ended on."""
    from . import analysis as an
    from . import scene as scene_mod
    from .observers import SimulationDiverged

    path = Path(path)
    failed = path.with_suffix(".failed")
    relaxed = relaxed_dir(path)
    stop = path.parent / STOP_FILE
    t0 = _time.perf_counter()
    earlier = 0.0     # a resumed run's earlier legs, as its checkpoint records them
    grew = []         # the window stops it went on from (grow), for the sweep's log
    status = "done"
    if failed.exists() and not retry_failed:
        return {"status": "failed", "message": failed.read_text().strip(), "wall": 0.0}
    if not path.exists():
        from .checkpoint import RunInterrupted, checkpoint_path, compute_of

        if stop.exists():      # the sweep is stopping: not started
            return {"status": "stopped", "time": None, "wall": 0.0}
        scene = scene_mod.loads(scene_toml, overrides)
        part = path.with_name(path.stem + ".part.nc")
        part.parent.mkdir(parents=True, exist_ok=True)
        ckpt = checkpoint_path(part)
        # where a failed run keeps its good frames and its last good state
        kept = ((part, _failed_output(path)), (ckpt, checkpoint_path(_failed_output(path))))
        grow_from = _outgrown(path, scene, grow) if retry_failed and not ckpt.exists() else None
        if grow_from is not None:
            # it failed because a cell outgrew its windows, and the scene now has larger
            # ones (or may grow them): it goes on from its last good state, with the
            # frames before it
            for src, dst in kept:
                if dst.exists():
                    dst.replace(src)
        if grow:
            scene = _grown_scene(scene, ckpt, outgrown=grow_from is not None)
        status = "ran"
        kw = dict(progress=False, png=False, quiet=True, relaxed=relaxed, stop_file=stop)
        try:
            earlier = (compute_of(ckpt) or 0.0) if ckpt.exists() else 0.0
            legs = []        # how each leg of this process began
            while True:
                try:
                    _run_or_resume(scene, part, ckpt, kw, legs)
                    break
                except SimulationDiverged as exc:
                    bigger = _next_window(scene, exc) if grow and ckpt.exists() else None
                    if bigger is None:
                        raise
                    # the check asked for larger windows: go on from the last checkpoint
                    # there, this process's compute counted once (earlier stays)
                    grew.append(f"cell {exc.cell} outgrew {scene.numerics.window:g} at "
                                f"t = {exc.time:g}, went on on "
                                f"{f'{bigger:g}' if bigger else 'the whole box'}")
                    scene = scene.with_overrides({"numerics.window": bigger})
                finally:
                    if legs[:1] == ["ran"]:
                        earlier = 0.0   # no checkpoint, or another scene's: started over
            status = "resumed" if legs[0] == "resumed" else "ran"
        except RunInterrupted as exc:   # OUT/STOP: checkpointed, to resume next time
            return {"status": "stopped", "time": exc.time,
                    "wall": earlier + _time.perf_counter() - t0}
        except SimulationDiverged as exc:
            # the good frames stay readable (OUT/NAME.failed.nc) and the last good state
            # with them (OUT/NAME.failed.ckpt.npz): a run stopped late still says what
            # its layer did; the observables are not taken from it
            message = str(exc)
            for src, dst in kept:
                if src.exists():
                    src.replace(dst)
                    message = message.replace(str(src), str(dst))
            failed.write_text(f"{message}\n")
            return {"status": "failed", "message": message, "grew": grew,
                    "wall": earlier + _time.perf_counter() - t0}
        part.rename(path)
        ckpt.unlink(missing_ok=True)   # the run is complete: nothing left to resume
        failed.unlink(missing_ok=True)
    res = an.summary(path, t_min=t_min, **analysis)
    res.update(status=status, wall=earlier + _time.perf_counter() - t0)
    if grow:
        # the windows the run ended on, which growth may have made larger than its
        # scene's; read from the output, so a run found complete says it too
        res["where"] = {"numerics.window": _output_window(path)}
        res["grew"] = grew
    return res


# ----------------------------------------------------------------------------------------
# the sweep

def _client(scheduler: str | None, workers: int):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    import dask

    # No heartbeat deadline on this machine's own workers: the scheduler restarts a
    # worker it has not heard from in worker-ttl (5 minutes by default), killing its
    # run before it can checkpoint, and a suspended sweep (Ctrl-Z, SIGSTOP, a laptop
    # asleep) misses every heartbeat. A worker that dies is still seen at once, by its
    # nanny; a --scheduler keeps its own setting.
    with dask.config.set({"distributed.scheduler.worker-ttl": None}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
    return Client(cluster), cluster


# OUT/STOP stops a sweep: every run checkpoints within STOP_STEPS steps and returns, the
# runs not begun are not begun; the sweep then exits, and started again resumes them
STOP_FILE = "STOP"


STOP_STEPS = StopOnSignal.STOP_FILE_EVERY


class SweepStopped(Exception):
    """The sweep was stopped (``OUT/STOP``, SIGINT or SIGTERM) with ``left`` runs to do,
    each checkpointed where it was."""

    def __init__(self, left: int):
        super().__init__(f"sweep stopped with {left} runs left")
        self.left = left


CSV_OBSERVABLES = ("rearrangement_rate", "deformation", "speed", "vicsek", "state")


def csv_rows(sweep: Sweep, results: dict[int, dict]) -> list[dict]:
    """One row per finished run: every grid key by its scene name, the formulation
    (``model.velocity``), ``seed``, ``cells``, ``duration``, ``t_min``, the observables,
    the run's ``status`` and ``wall`` seconds. Runs that diverged keep a row with
    ``state = diverged``."""
    points = sweep.points()
    rows = []
    for i in sorted(results):
        point, res = points[i], results[i]
        sc = sweep.scene(point)
        row = {k: v for k, v in point.items()}
        row.update(ran_with(sweep, point, res))   # what a [[where]] may change, run by run
        row.setdefault("model.velocity", sc.model.velocity)
        row.setdefault("seed", sc.seed)
        row["cells"] = sc.cells.count
        row["duration"] = sc.time.duration
        row["t_min"] = res.get("t_min", sweep.t_min)
        for k in CSV_OBSERVABLES:
            row[k] = res.get(k, "diverged" if k == "state" else float("nan"))
        row["status"] = res.get("status", "")
        row["wall"] = round(float(res.get("wall", 0.0)), 1)
        rows.append(row)
    return rows


def ran_with(sweep: Sweep, point: dict, res: dict | None = None) -> dict:
    """``{key: value}`` of the keys a ``[[where]]`` sets, as run ``point`` ran (or will
    run) with. A run taken from the results table (``res`` of :func:`recorded`) keeps
    the values its row has; where the table had no column for a key, no ``[[where]]``
    set it then, so the run had the value of ``[set]`` and the grid: a ``[[where]]``
    added later does not relabel it."""
    from . import scene as scene_mod
    from .scene import flat_items

    if not sweep.where_keys:
        return {}
    done = (res or {}).get("where")
    if done is None:
        flat = dict(flat_items(sweep.scene(point)))
    elif all(k in done for k in sweep.where_keys):
        return {k: done[k] for k in sweep.where_keys}
    else:
        flat = {**dict(flat_items(scene_mod.loads(sweep.base_toml, {**sweep.set, **point},
                                                   name=sweep.name))), **done}
    return {k: flat.get(k, "") for k in sweep.where_keys}


def write_csv(sweep: Sweep, results: dict[int, dict], path=None,
              kept: list[dict] | None = None) -> Path:
    """:func:`csv_rows` to ``path`` (default the sweep's ``csv``), replaced atomically
    so that a stopped sweep leaves a complete file of the runs that finished.

    ``kept``: rows of the table as it was (:func:`table_rows`); those of points not in
    ``results`` (not finished yet in this pass, or no longer in the grid) are written
    as they were, so that the table never loses a row while a sweep runs."""
    import csv

    path = Path(path or sweep.csv)
    rows = csv_rows(sweep, results)
    if kept:
        points = sweep.points()
        for r in kept:
            i = _point_index(r, points)
            if i in results:
                continue
            if i < len(points) and any(k not in r for k in sweep.where_keys):
                # a column added since the row was written: what that run ran with
                r = {**r, **ran_with(sweep, points[i],
                                     {"where": {k: r[k] for k in sweep.where_keys
                                                if k in r}})}
            rows.append(r)
        # in point order; rows of no point last, in their old order (the sort is stable)
        rows.sort(key=lambda r: _point_index(r, points))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    cols = list(dict.fromkeys(k for r in rows for k in r))
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    tmp.replace(path)
    return path


def row_is(row: dict, point: dict) -> bool:
    """Whether results-table ``row`` holds grid ``point`` (every key of the point, values
    compared by :func:`same_value`)."""
    return all(k in row and same_value(row[k], v) for k, v in point.items())


def _point_index(row: dict, points: list[dict]) -> int:
    """The index of the grid point ``row`` belongs to; rows of no point sort last."""
    return next((i for i, p in enumerate(points) if row_is(row, p)), len(points))


def table_rows(sweep: Sweep) -> list[dict]:
    """Every row of the sweep's results table as read (empty if there is none)."""
    import csv

    if sweep.csv is None or not Path(sweep.csv).is_file():
        return []
    with open(sweep.csv, newline="") as fh:
        return list(csv.DictReader(fh))


def same_value(text, value) -> bool:
    """Whether a results-table cell ``text`` holds ``value`` (numbers as numbers)."""
    try:
        return float(text) == float(value)
    except (TypeError, ValueError):
        return str(text) == str(value)


def recorded(sweep: Sweep, rows: dict[int, dict] | None = None) -> dict[int, dict]:
    """The finished runs in the sweep's results table, as results by point index.

    The table is small and committed; the runs' netCDF files are large and are not. A
    sweep restarted where its run files are gone (another machine) takes these rows
    instead of running the points again; a point whose run file (finished or
    interrupted) exists is analysed or continued from the file as usual. Rows of runs that diverged are not taken (they are retried
    like any missing run). ``rows``: :func:`committed_rows` when the caller has them."""
    out = {}
    for i, r in (committed_rows(sweep) if rows is None else rows).items():
        if r.get("state") in ("", "diverged"):
            continue
        res = {k: (r[k] if k == "state" else float(r[k])) for k in CSV_OBSERVABLES}
        # the row's status (ran, resumed) and compute stay what the run that made it
        # recorded: a fresh machine taking the table must not relabel its history
        res.update(status=r.get("status") or "recorded", wall=float(r.get("wall") or 0.0),
                   t_min=float(r["t_min"]), cells=int(r["cells"]),
                   where={k: r[k] for k in sweep.where_keys if k in r})
        out[i] = res
    return out


def committed_rows(sweep: Sweep, rows: list[dict] | None = None) -> dict[int, dict]:
    """The rows of the sweep's results table by point index (the first row of each
    point), whatever their state. ``rows``: :func:`table_rows` when the caller has them."""
    rows = table_rows(sweep) if rows is None else rows
    out = {}
    for i, point in enumerate(sweep.points()):
        for r in rows:
            if row_is(r, point):
                out[i] = r
                break
    return out


def _keep_history(res: dict, row: dict | None, where_keys=()) -> dict:
    """A run found complete (or found failed) on this machine is analysed again, which
    takes seconds: keep the compute and status its committed row records, and the
    ``[[where]]`` values it ran with (those the row has; :func:`ran_with` fills the
    others from ``[set]``, not from a ``[[where]]`` added since)."""
    if row is None or res["status"] not in ("done", "failed"):
        return res
    # a failure found on disk (its .failed note: no compute now) keeps the committed
    # failure's record; a run that failed anew (a retry) is its own record
    if res["status"] == "failed" and (row.get("status") != "failed" or res.get("wall", 0.0) > 0):
        return res
    res = {**res, "where": {k: row[k] for k in where_keys if k in row}}
    if not row.get("wall"):
        return res
    return {**res, "wall": float(row["wall"]), "status": row.get("status") or res["status"]}


def submission_order(sweep: Sweep, indices: list[int]) -> list[int]:
    """The runs ``indices`` (of :meth:`Sweep.points`) in the order the workers take
    them: complete ones first (they are only analysed), interrupted runs next (a
    checkpoint to continue), then the first run of each
    relaxation (:mod:`spectralcells.relaxed`), then the second of each, and so on, in
    grid order within each: runs that would relax alike do not start at once, and the
    later ones read the first one's relaxed state."""
    from . import relaxed
    from .checkpoint import checkpoint_path

    points = sweep.points()
    rank, seen = {}, {}
    for i in indices:
        path = sweep.run_path(points[i])
        if path.exists():          # complete: only analysed, it relaxes nothing
            rank[i] = -2
            continue
        if checkpoint_path(path.with_name(path.stem + ".part.nc")).exists():
            rank[i] = -1
            continue
        try:
            k = relaxed.key(sweep.scene(points[i]))
        except (SceneError, OSError):     # its run says what is wrong with it
            k = f"point {i}"
        rank[i] = seen.get(k, 0)
        seen[k] = rank[i] + 1
    return sorted(indices, key=lambda i: (rank[i], i))


def run(sweep: Sweep, scheduler: str | None = None, workers: int = 1,
        retry_failed: bool = False, log=print, plots: bool = True):
    """Run every point of ``sweep`` on Dask, combine and plot. Returns the combined
    :func:`combine` dataset (also written to ``OUT/observables.nc``)."""
    from dask.distributed import as_completed

    sweep.out.mkdir(parents=True, exist_ok=True)
    stop = sweep.out / STOP_FILE
    if stop.exists():       # the stop of an earlier sweep, or one asked for before it began
        stop.unlink()
    points = sweep.points()
    def gone(point):   # neither a finished nor an interrupted run file: another machine
        path = sweep.run_path(point)
        return not path.exists() and not path.with_name(path.stem + ".part.nc").exists()

    table = table_rows(sweep)
    committed = committed_rows(sweep, table)
    results = {i: res for i, res in recorded(sweep, committed).items() if gone(points[i])}
    for i in sorted(results):
        log(f"[recorded] {sweep.run_path(points[i]).name}: {results[i]['state']} "
            f"(from {sweep.csv})")
    client, cluster = _client(scheduler, workers)
    try:
        futures = {}
        token = uuid.uuid4().hex[:8]   # a rerun on a long-lived scheduler gets fresh keys
        todo = submission_order(sweep, [i for i in range(len(points)) if i not in results])
        for pos, i in enumerate(todo):
            fut = client.submit(run_point, sweep.base_toml, sweep.overrides(points[i]),
                                str(sweep.run_path(points[i])), sweep.t_min,
                                sweep.analysis, retry_failed, sweep.grow_windows,
                                key=f"{sweep.name}-{token}-{i}", pure=False,
                                priority=len(todo) - pos)
            futures[fut] = i
        done = len(results)
        stopped = 0
        pending = as_completed(futures)
        while True:
            try:
                fut = next(pending)
            except StopIteration:
                break
            except KeyboardInterrupt:      # SIGINT, or SIGTERM by the command line
                if stop.exists():          # a second one: no waiting
                    raise
                stop.touch()
                log(f"stopping: each run writes a checkpoint within {STOP_STEPS} steps "
                    f"({stop} asks them to; again to stop at once)")
                continue
            i = futures[fut]
            res = fut.result()
            name = sweep.run_path(points[i]).name
            if res["status"] == "stopped":
                stopped += 1
                if res.get("time") is not None:
                    log(f"[stopped] {name} at t = {res['time']:g} (checkpointed)")
                continue
            done += 1
            results[i] = _keep_history(res, committed.get(i), sweep.where_keys)
            write_csv(sweep, results, kept=table)
            log(f"[{done}/{len(points)}] {name}: {res['status']}"
                + (f" {res.get('state', '')} ({res['wall']:.1f} s)"
                   if res["status"] != "failed" else f": {res.get('message', '')}")
                + "".join(f"; {g}" for g in res.get("grew", [])))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    if stopped:
        stop.unlink(missing_ok=True)
        log(f"stopped: {len(points) - done} runs left (their checkpoints resume them: run "
            "the sweep again)")
        raise SweepStopped(len(points) - done)
    ds = combine(sweep, [results[i] for i in range(len(points))])
    path = sweep.out / "observables.nc"
    tmp = path.with_name("observables.part.nc")
    ds.to_netcdf(tmp)
    tmp.replace(path)
    log(f"wrote {path}")
    log(f"wrote {sweep.csv}")
    if plots and sweep.plots:
        for fig in draw(sweep, ds):
            log(f"wrote {fig}")
    return ds


def combine(sweep: Sweep, results: list[dict]):
    """The observables of all runs as one Dataset with the grid keys as dimensions.

    ``state`` is an integer code (``flag_values``/``flag_meanings``: -2 diverged,
    -1 unknown, 0 jammed, 1 liquid, 2 flocking); ``wall`` is the seconds a run took
    (0 for one found complete)."""
    import xarray as xr

    dims = sweep.dims
    shape = tuple(len(v) for v in sweep.grid.values())
    coords = {}
    for k, vals in sweep.grid.items():
        arr = np.asarray(vals)
        coords[dims[k]] = (dims[k], arr.astype(str) if arr.dtype.kind in "OU" else arr,
                           {"scene_key": k})
    data = {name: np.full(shape, np.nan) for name in OBSERVABLES + ("wall",)}
    state = np.full(shape, STATE_CODES["unknown"], dtype=np.int8)
    for flat, res in enumerate(results):
        idx = np.unravel_index(flat, shape)
        if res.get("status") == "failed":
            state[idx] = STATE_CODES["diverged"]
            continue
        for name in data:
            data[name][idx] = res.get(name, np.nan)
        state[idx] = STATE_CODES.get(res.get("state", "unknown"), -1)
    order = list(dims.values())
    variables = {name: (order, arr) for name, arr in data.items()}
    variables["state"] = (order, state, {
        "flag_values": np.array(sorted(STATE_CODES.values()), dtype=np.int8),
        "flag_meanings": " ".join(k for k, _ in sorted(STATE_CODES.items(), key=lambda kv: kv[1]))})
    ds = xr.Dataset(variables, coords=coords)
    units = {"rearrangement_rate": "cells/time", "rearrangement_rate_per_cell": "1/time",
             "deformation": "1", "speed": "length/time", "vicsek": "1", "wall": "s"}
    for name, u in units.items():
        ds[name].attrs["units"] = u
    ds.attrs.update(sweep=sweep.name, t_min=-1.0 if sweep.t_min is None else float(sweep.t_min),
                    base_scene_toml=sweep.base_toml, set=json.dumps(sweep.set),
                    analysis=json.dumps(sweep.analysis), n_cells=_first(results, "cells"))
    return ds


def _first(results, key):
    for r in results:
        if key in r:
            return r[key]
    return -1


def draw(sweep: Sweep, ds) -> list[Path]:
    """The figures of the sweep file's ``[[plot]]`` tables, as PNGs in the run directory."""
    from . import plotting

    dims = sweep.dims
    out = []
    for n, p in enumerate(sweep.plots):
        name = p.get("name", f"{sweep.name}_{p['kind']}{n}")
        path = sweep.out / f"{name}.png"
        if p["kind"] == "phase":
            plotting.phase_diagram(ds, path, x=dims[p.get("x", "model.alpha")],
                                   y=dims[p.get("y", "model.zeta")],
                                   panel=dims.get(p["hue"]) if "hue" in p else None,
                                   title=p.get("title"))
        else:
            ys = p.get("y", ["rearrangement_rate", "deformation", "speed", "vicsek"])
            plotting.sweep_curves(ds, path, x=dims[p["x"]], ys=[ys] if isinstance(ys, str) else ys,
                                  hue=dims.get(p["hue"]) if "hue" in p else None,
                                  title=p.get("title"))
        out.append(path)
    return out


# ----------------------------------------------------------------------------------------
# command line

def _run_or_resume(scene, part: Path, ckpt: Path, kw: dict, legs: list) -> None:
    """Run ``scene`` into ``part``: from its checkpoint where there is one (an
    interrupted run, also one stopped in its relaxation: no ``.part.nc`` yet), from the
    start where there is none or it is another scene's. Appends to ``legs`` how this
    leg began, ``"resumed"`` or ``"ran"`` (also when a guard then stops it)."""
    from .runner import run_scene

    if ckpt.exists():
        legs.append("resumed")
        try:
            run_scene(scene, part, resume=True, **kw)
            return
        except SceneError:   # checkpoint of another scene or unusable: start over
            legs.pop()
    legs.append("ran")
    run_scene(scene, part, force=True, **kw)


def _output_window(path: Path) -> float:
    """``numerics.window`` of the scene a finished output says it ran."""
    import netCDF4

    with netCDF4.Dataset(path) as ds:
        return _window_of(str(ds.scene_toml))


def _window_of(scene_toml: str) -> float:
    """``numerics.window`` of a scene's TOML (0: the whole box)."""
    from . import scene as scene_mod

    return float(scene_mod.loads(scene_toml).numerics.window)


def _failed_output(path: Path) -> Path:
    """Where a failed run at ``path`` keeps its good frames (``NAME.failed.nc``; its last
    good state is that file's checkpoint, ``NAME.failed.ckpt.npz``)."""
    return path.with_name(path.stem + ".failed.nc")


def _next_window(scene, exc) -> float | None:
    """The windows a run stopped by ``exc`` goes on on with ``grow_windows``: those the
    ``window`` check asks for (0: the whole box); ``None`` for any other stop."""
    from .guards import larger_window

    w = scene.numerics.window
    if getattr(exc, "check", None) != "window" or not w:
        return None
    return larger_window(w, min(scene.domain.size), scene.cells.radius)


def _checkpoint_toml(ckpt: Path) -> str | None:
    """The scene TOML a checkpoint was written with; ``None`` where it cannot be read."""
    try:
        with np.load(ckpt, allow_pickle=False) as z:
            return str(z["scene_toml"])
    except (OSError, KeyError, ValueError):
        return None


def _grown_scene(scene, ckpt: Path, outgrown: bool = False):
    """``scene`` on the windows a run's checkpoint has grown to (``grow_windows``: a run
    stopped after it grew goes on on them, not on the smaller ones its scene names),
    and on the next larger ones where ``outgrown`` (its failure on those windows being
    retried). The scene as it is where the checkpoint differs otherwise."""
    from .checkpoint import differences
    from .guards import larger_window

    toml = _checkpoint_toml(ckpt) if ckpt.is_file() else None
    if toml is None or not scene.numerics.window:   # none, or the scene on the box
        return scene
    w = _window_of(toml)
    if w == scene.numerics.window:
        on = scene
    elif not w or w > scene.numerics.window:
        on = scene.with_overrides({"numerics.window": w})
    else:
        return scene           # the scene's are the larger (a [[where]]): they grow it
    try:
        if differences(toml, on):
            return scene
    except SceneError:
        return scene
    if outgrown and w:
        on = on.with_overrides({"numerics.window": larger_window(
            w, min(scene.domain.size), scene.cells.radius)})
    return on


def _outgrown(path: Path, scene, grow: bool = False) -> Path | None:
    """The checkpoint a failed run at ``path`` left (``NAME.failed.ckpt.npz``) where
    ``scene`` goes on from it on larger windows: the run had stopped because a cell
    outgrew its window, and a ``[[where]]`` has given it larger ones since
    (:func:`spectralcells.checkpoint.window_growth`), or ``grow`` (the sweep's
    ``grow_windows``) lets it grow them. ``None`` where there is none, it cannot be
    read or the scene differs otherwise."""
    from .checkpoint import checkpoint_path, differences, window_growth

    ckpt = checkpoint_path(_failed_output(path))
    note = path.with_suffix(".failed")
    if not ckpt.is_file():
        return None
    toml = _checkpoint_toml(ckpt)
    if toml is None:
        return None
    try:
        if window_growth(toml, scene) is not None:    # a [[where]] gave it larger ones
            return None if differences(toml, scene) else ckpt
        on_windows = note.is_file() and note.read_text().startswith("check 'window'")
        if grow and on_windows and _grown_scene(scene, ckpt, outgrown=True) is not scene:
            return ckpt
    except SceneError:
        return None
    return None


def _progress(path: Path, scene, retry_failed: bool = False, grow: bool = False) -> str:
    """Where an interrupted run stands, from its checkpoint (``""`` for none): the time
    ``scene``'s run resumes at, of its relaxation or of its run, and on which windows
    where they grow; or that the run starts again, where the checkpoint cannot be read
    or was written with other settings (a ``[[where]]`` changed since, say), as
    :func:`run_point` then does. ``retry_failed``: a failed run that outgrew its windows
    goes on from its last checkpoint on the larger ones the scene now has (or, with
    ``grow``, the sweep's ``grow_windows``, on those the window check asks for)."""
    from .checkpoint import checkpoint_path, differences, growth_text, window_growth

    ckpt = checkpoint_path(path.with_name(path.stem + ".part.nc"))
    failed = ""
    outgrown = _outgrown(path, scene, grow) if not ckpt.is_file() and retry_failed else None
    if outgrown is not None:
        ckpt, failed = outgrown, " from the failed run's checkpoint"
    if not ckpt.is_file():
        return ""
    named = scene.numerics.window
    if grow:
        scene = _grown_scene(scene, ckpt, outgrown=bool(failed))
    try:
        with np.load(ckpt, allow_pickle=False) as z:
            phase, t = str(z["phase"]), float(z["time"])
            diff = differences(str(z["scene_toml"]), scene)
            grows = window_growth(str(z["scene_toml"]), scene)
    except (OSError, KeyError, ValueError, SceneError):
        return "  [a checkpoint that cannot be read: the run starts again]"
    if diff:
        k, new, old = diff[0]
        return f"  [a checkpoint with {k} = {old!r}, not {new!r}: the run starts again]"
    on = f" on {growth_text(*grows)}" if grows else ""
    if not grows and scene.numerics.window != named:
        w = scene.numerics.window
        on = f" on the windows it grew to ({f'{w:g}' if w else 'the whole box'})"
    if phase == "relax":
        return f"  [resumes its relaxation{failed} at {t:g} of {scene.cells.relax:g}{on}]"
    return f"  [resumes{failed} at t = {t:g} of {scene.time.duration:g}{on}]"


def _relaxation(path: Path, scene) -> str:
    """Whether ``scene``'s run at ``path``, not begun, finds its relaxed state kept (by
    this tree's source: what a sweep started now would read) or relaxes."""
    from . import relaxed

    if scene.cells.relax <= 0:
        return ""
    if relaxed.has(relaxed_dir(path), scene):
        return "  [its relaxation is kept]"
    return "  [relaxes]"


def _cmd(args):
    if args.workers < 1:
        raise SceneError(f"--workers must be at least 1, got {args.workers}")
    sweep = load(args.sweep, reduced=args.reduced, out=args.out)
    n = len(sweep.points())
    if args.dry_run:
        table = recorded(sweep)
        for i, point in enumerate(sweep.points()):
            path = sweep.run_path(point)
            done = path.exists() or i in table
            # what a [[where]] changes for this run, so that the listing shows it (a
            # recorded run: what it ran with, which a [[where]] added later does not set)
            over = sweep.overrides(point)
            if i in table:
                over = {**over, **ran_with(sweep, point, table[i])}
            extra = ", ".join(f"{k} = {over[k]!r}" for k in sweep.where_keys
                              if k in over and (k not in sweep.set
                                                or not same_value(over[k], sweep.set[k])))
            where_it_stands = ""
            if not done:
                scene = sweep.scene(point)
                where_it_stands = (_progress(path, scene, args.retry_failed,
                                             sweep.grow_windows)
                                   or _relaxation(path, scene))
            print(f"{'done ' if done else 'to do'}  {path}"
                  + (f"  ({extra})" if extra else "") + where_it_stands)
        print(f"{n} runs")
        return 0
    if args.csv:
        from dataclasses import replace

        sweep = replace(sweep, csv=Path(args.csv))
    from .outputlock import OutputLock

    import signal

    def term(signum, frame):       # SIGTERM as Ctrl-C: the runs checkpoint and stop
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, term)
    # one sweep per run directory: a second one exits 2 before it submits any run
    try:
        with OutputLock(sweep.out / "observables.nc"):
            print(f"sweep {sweep.name}: {n} runs into {sweep.out}")
            run(sweep, scheduler=args.scheduler, workers=args.workers,
                retry_failed=args.retry_failed, plots=not args.no_plot)
    except SweepStopped:
        return 130
    finally:
        signal.signal(signal.SIGTERM, old)
    return 0


def add_parser(sub):
    p = sub.add_parser("sweep", help="run a parameter sweep on Dask",
                       description="Run a grid of scenes on Dask distributed, combine their "
                                   "observables, draw the sweep's figures.")
    p.add_argument("sweep", help="sweep file (TOML)")
    p.add_argument("--reduced", action="store_true",
                   help="apply the file's [reduced] table (shorter runs, fewer points)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="address of a running Dask scheduler (default: a LocalCluster)")
    p.add_argument("--workers", type=int, default=1,
                   help="LocalCluster worker processes, one thread each (default 1)")
    p.add_argument("--out", help="run directory (default: the file's out, or out/sweeps/NAME)")
    p.add_argument("--csv", help="results table, one row per run (default: the file's csv, "
                                 "or OUT/NAME.csv)")
    p.add_argument("--retry-failed", action="store_true", help="rerun runs that diverged")
    p.add_argument("--dry-run", action="store_true", help="list the runs and stop")
    p.add_argument("--no-plot", action="store_true", help="no figures")
    p.set_defaults(func=_cmd)
