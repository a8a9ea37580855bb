"""``spectralcells run``: a scene file in, a netCDF dataset (and a PNG snapshot) out.

Exit status: 0 done; 1 a guard stopped the run (:class:`SimulationDiverged`: the
output keeps every good frame, the checkpoint the last good state); 2 invalid input
(nothing was written or touched); 130 / 143 stopped by SIGINT / SIGTERM after writing
a checkpoint (continue with ``--resume``).

Checkpoints (``out/NAME.ckpt.npz``, :mod:`spectralcells.checkpoint`) are written every
``output.checkpoint_interval`` time units of the relaxation and of the run, right after
relaxation, on SIGINT/SIGTERM and at the end. ``--resume`` continues from the last one,
also after SIGKILL, writing each frame at its own index of the same file (a run stopped
during relaxation finishes it and then writes the file from its first frame): the
result is bit-identical to an uninterrupted run. A finished run can be extended with
``--resume --set time.duration=LONGER``.
"""
from __future__ import annotations

import os
import sys
import time as _time
from pathlib import Path

from . import scene as scene_mod
from .scene import SceneError


def output_path(scene, out: str | None) -> Path:
    if out:
        return Path(out)
    if scene.output.path:
        return Path(scene.output.path)
    return Path("out") / f"{scene.name}.nc"


# Rough count of (cell, ny, nx) float64-sized arrays alive during a step (fields,
# spectra, rates, scheme history, FFTW buffers, temporaries): only used to refuse a
# scene that cannot fit in memory before anything is written.
_ARRAYS_PER_STEP = 20
_ARRAYS_ACCURACY = 12


def preflight(scene, out: Path, force: bool, resume: bool) -> None:
    """Everything about the command line and the machine that can be checked before a
    file is touched; raises :class:`SceneError`. :func:`run_scene` runs the two halves
    on either side of taking the output's lock: what another run could change (does
    the output exist?) is only looked at while holding it."""
    preflight_paths(scene, out, force, resume)
    preflight_existing(out, force, resume)


def preflight_existing(out: Path, force: bool, resume: bool) -> None:
    """The checks that depend on which files exist (run under the output's lock)."""
    from .checkpoint import checkpoint_path

    ckpt = checkpoint_path(out)
    if resume:
        if not out.exists() and not ckpt.exists():
            raise SceneError(f"cannot resume: output {str(out)!r} does not exist "
                             "(run without --resume)")
    elif out.exists() and not force:
        hint = " or --resume to continue it from its checkpoint" if ckpt.exists() else ""
        raise SceneError(f"output {str(out)!r} exists: pass --force to overwrite it{hint}")


def preflight_paths(scene, out: Path, force: bool, resume: bool) -> None:
    """The checks of the command line, the output's folder, the frames the scene
    writes and the machine's memory."""
    scene_mod.check_output_interval(scene)
    if resume and force:
        raise SceneError("--resume and --force exclude each other: --resume continues "
                         f"{str(out)!r}, --force starts it again")
    if out.is_dir():
        raise SceneError(f"output {str(out)!r} is a directory: give a file name, e.g. "
                         f"--out {out / (scene.name + '.nc')}")
    folder = out.parent if str(out.parent) else Path(".")
    probe = folder
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise SceneError(f"cannot write output {str(out)!r}: {str(probe)!r} is not a writable "
                         "directory")
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        phys = 0
    ny, nx = scene.domain.shape
    points = ny * nx
    if scene.numerics.window:   # each cell on its window, plus a few box-sized fields
        points = round(scene.numerics.window / scene.domain.spacing) ** 2
    arrays = _ARRAYS_PER_STEP
    if scene.guards.accuracy_every > 0:   # the accuracy guard's two simulations
        arrays += _ARRAYS_ACCURACY
    need = arrays * 8 * (scene.cells.count * points + 16 * ny * nx)
    if phys and need > phys:
        where = f"windows of {scene.numerics.window:g}" if scene.numerics.window else \
            f"a {nx}x{ny} grid"
        raise SceneError(f"{scene.cells.count} cells on {where} need about "
                         f"{need / 2**30:.0f} GiB, more than this machine's "
                         f"{phys / 2**30:.0f} GiB: reduce cells.count or the grid"
                         + ("" if scene.numerics.window else
                            ", or put the cells on windows (numerics.window)"))


def _output_frames(out: Path, scene) -> tuple[int, int]:
    """``(frames, start_step)`` of an existing output; an unreadable one is an error."""
    import netCDF4

    try:
        with netCDF4.Dataset(out, "r") as ds:
            return len(ds.dimensions["time"]), int(getattr(ds, "start_step", 0))
    except (OSError, KeyError, RuntimeError) as exc:
        raise SceneError(f"cannot resume: output {str(out)!r} is unreadable ({exc})") from None


def run_scene(scene, out, force: bool = False, progress: bool = True, png: bool = True,
              quiet: bool = False, resume: bool = False, checkpoint: bool = True,
              overrides: dict | None = None, command: str | None = None, relaxed=None,
              stop_file=None):
    """Run ``scene`` and write ``out``; returns the final :class:`State`.

    Refuses to overwrite an existing ``out`` unless ``force``; ``resume`` continues it
    from its checkpoint. ``checkpoint=False`` writes no checkpoint file (and cannot be
    resumed). ``overrides``: the ``--set`` values ``scene`` was built with, stored in
    the checkpoint so that ``--resume`` applies them again (:func:`resume_scene`);
    ``command``: the command line, for the output's ``history``; ``relaxed``: a
    directory of relaxed states to read this scene's from, or to keep it in
    (:mod:`spectralcells.relaxed`; a sweep's points share it); ``stop_file``: a path
    whose appearance stops the run as SIGTERM does (checkpoint, then
    :class:`spectralcells.checkpoint.RunInterrupted`). Holds the output's
    lock (:mod:`spectralcells.outputlock`) from before the first file is touched to
    the end. Raises :class:`SceneError` (bad input, or the output is being written by
    another run: nothing touched), :class:`SimulationDiverged` (a guard fired) or
    :class:`spectralcells.checkpoint.RunInterrupted` (SIGINT/SIGTERM)."""
    from .outputlock import OutputLock

    out = Path(out)
    preflight_paths(scene, out, force, resume)
    lock = OutputLock(out)
    lock.acquire()
    try:
        if lock.stale_pid is not None and not quiet:
            sys.stderr.write(f"spectralcells: note: {str(out)!r} was last locked by pid "
                             f"{lock.stale_pid}, which is no longer running\n")
        preflight_existing(out, force, resume)
        return _run_locked(scene, out, force, progress, png, quiet, resume, checkpoint,
                           overrides or {}, command, relaxed, stop_file)
    finally:
        lock.release()


def _history(command: str | None, scene) -> str:
    from datetime import datetime, timezone

    from . import __version__

    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    what = command or f"spectralcells.runner.run_scene (scene {scene.name!r})"
    return f"{stamp} spectralcells {__version__}: {what}"


def _thread_warnings(scene) -> list[str]:
    """What a run on several threads should know: without the shared OpenMP runtime
    (spectralcells/__init__.py) two threads gain less on windows."""
    import spectralcells

    if scene.numerics.threads > 1 and not spectralcells.SHARED_OPENMP:
        return [f"numerics.threads = {scene.numerics.threads} with FFTW and numba on two "
                "OpenMP runtimes (pyFFTW imported before spectralcells, no libgomp.so.1, "
                "or SPECTRALCELLS_SHARED_OPENMP=0): threads gain less, 1.1-1.3x against "
                "1.3-1.6x on windows (docs/performance.md, Threads)"]
    return []


def _run_locked(scene, out: Path, force, progress, png, quiet, resume, checkpoint,
                overrides, command, relaxed=None, stop_file=None):
    from . import checkpoint as ck
    from .accuracy import AccuracyGuard
    from .guards import DivergenceGuard, SimulationDiverged
    from .observers import NetCDFWriter, ProgressBar
    from .simulation import Frame, Simulation, initial_state, start_relaxation

    ckpt_path = ck.checkpoint_path(out)
    t0 = _time.perf_counter()
    guards_on = scene.guards.every > 0
    for line in _thread_warnings(scene):
        sys.stderr.write(f"spectralcells: warning: {line}\n")

    # the wall seconds of the run's earlier legs (a resumed run's checkpoint records
    # them), so that each checkpoint records what the whole run has taken
    before = 0.0

    def compute() -> float:
        return before + (_time.perf_counter() - t0)

    with ck.StopOnSignal(stop_file=stop_file) as stop:
        relaxation = None
        grown_note = ""
        if resume:
            saved = ck.load(ckpt_path)
            ck.check_compatible(saved, scene, ckpt_path)
            before = saved.compute or 0.0
            overrides = {**saved.overrides, **overrides}
            relaxation = saved.relaxation
            if relaxation is None:
                if not out.exists():
                    raise SceneError(f"cannot resume: output {str(out)!r} does not exist "
                                     "(run without --resume)")
                frames, start_step = _output_frames(out, scene)
                need = (saved.state.step - start_step) // max(1, scene.output_every) + 1
                if frames < need:
                    raise SceneError(f"cannot resume: output {str(out)!r} holds {frames} "
                                     f"frames but the checkpoint at t = {saved.state.time:g} "
                                     f"follows frame {need - 1}; start again with --force")
            ck.import_wisdom(saved.wisdom, use_cache=scene.numerics.wisdom)
            sim = Simulation(scene)
            grown = ck.window_growth(saved.scene_toml, scene)
            if grown is not None:   # a cell outgrew the windows: go on on larger ones
                saved = ck.grow_windows(saved, sim)
                grown_note = (f" ({ck.growth_text(*grown)} at "
                              f"{'relaxation ' if saved.relaxation else ''}"
                              f"t = {saved.state.time:g})")
                if saved.relaxation is not None:
                    relaxed = None   # a relaxation run partly on other windows: not kept
                relaxation = saved.relaxation   # the grown relaxation goes on, not the old
            ck.check_state(saved, sim, ckpt_path)   # before anything is written
            state = saved.state
        else:
            if ckpt_path.exists():
                ckpt_path.unlink()        # it belongs to the output being replaced
            sim = Simulation(scene)
            relaxation = start_relaxation(scene, sim.geometry)
        # a run resumed after its relaxation appends to its output; any other starts it
        resumed_run = resume and relaxation is None
        if relaxation is not None:
            relax_guard = (DivergenceGuard.from_scene(scene, phase="relaxation")
                           if guards_on else None)
            relax_ckpt = None
            if checkpoint and relaxation.state is not None:
                # the interval is in the relaxation's steps (cells.relax_dt)
                relax_ckpt = ck.Checkpointer(
                    ckpt_path, scene, scene.relaxation_scene().checkpoint_every,
                    guard=relax_guard,
                    skip_step=relaxation.state.step if resume else None, relaxation=relaxation,
                    overrides=overrides, compute=compute)
            stop.save_with(relax_ckpt)
            relax_obs = ([relax_guard] if relax_guard else []) + (
                [relax_ckpt] if relax_ckpt else []) + [stop]
            if progress:
                relax_obs.append(ProgressBar(desc="relax", every=10))
            try:
                sim, state = initial_state(scene, sim, relax_observers=relax_obs,
                                           relaxation=relaxation, relaxed=relaxed)
            except SimulationDiverged as exc:
                kept = (f"; the run had not started, {str(out)!r} was not written"
                        + (f", {str(ckpt_path)!r} keeps the relaxation at its step "
                           f"{relax_ckpt.last_step}"
                           if relax_ckpt is not None and relax_ckpt.last_step is not None
                           else ""))
                exc.args = (str(exc) + kept,) + exc.args[1:]
                raise

        guard = DivergenceGuard.from_scene(scene) if guards_on else None
        accuracy = AccuracyGuard.from_scene(
            scene, warn=lambda line: sys.stderr.write(f"spectralcells: warning: {line}\n"))
        ckpt = None
        if checkpoint:
            ckpt = ck.Checkpointer(ckpt_path, scene, scene.checkpoint_every, guard=guard,
                                   skip_step=state.step if resumed_run else None,
                                   overrides=overrides, compute=compute)
        stop.save_with(ckpt)
        writer = NetCDFWriter(out, scene, every=scene.output_every,
                              mode="a" if resumed_run else "w", guard=guard,
                              history=_history(command, scene) + grown_note,
                              accuracy=accuracy)
        # the accuracy check before the writer: a frame it stops at is not written
        observers = ([guard] if guard else []) + ([accuracy] if accuracy else []) + [writer] \
            + ([ckpt] if ckpt else []) + [stop]
        if progress:
            observers.append(ProgressBar(desc="resume" if resumed_run else "run", every=10))
        try:
            state = sim.run(state, scene.steps - state.step, observers)
            if ckpt is not None:       # the end state, to extend the run later
                ckpt.save(Frame(state, sim.evaluate(state), sim))
        except SimulationDiverged as exc:
            if writer.frames == 0 and not resumed_run:
                # not one frame passed the guards: a file without frames is no result,
                # and every other verb would have to refuse it
                out.unlink(missing_ok=True)
                kept = f"; no frame passed the guards, {str(out)!r} was not kept"
            else:
                kept = f"; {str(out)!r} keeps {writer.frames} good frames"
            if ckpt is not None and ckpt.last_step is not None:
                kept += f", {str(ckpt_path)!r} the state at step {ckpt.last_step}"
            exc.args = (str(exc) + kept,) + exc.args[1:]
            raise
    wall = _time.perf_counter() - t0
    if not quiet:
        what = "resumed" if resume else "wrote"
        print(f"{what} {out} ({scene.steps} steps of dt = {scene.time.dt:g}, "
              f"{_cells(scene.cells.count)} on {sim.grid.nx}x{sim.grid.ny}, {wall:.1f} s)")
    if png and scene.output.fields:
        try:
            from .plotting import snapshot
        except ImportError:
            return state
        pic = out.with_suffix(".png")
        snapshot(out, pic)
        if not quiet:
            print(f"wrote {pic}")
    return state


def _cells(n: int) -> str:
    return "1 cell" if n == 1 else f"{n} cells"


def resume_scene(scene_file, sets: list[str], out: Path):
    """``(scene, overrides)`` that continue the run stopped at ``out``: the scene file
    with the ``--set`` overrides the run was started with (stored in its checkpoint),
    then this command's. Whatever then differs from the run's stored scene beyond what
    may change on resume is refused by :func:`spectralcells.checkpoint.check_compatible`,
    naming the key. Without a readable checkpoint: the file with ``sets`` (the error
    comes from :func:`run_scene`)."""
    from . import checkpoint as ck

    new = dict(scene_mod.parse_override(s) for s in sets)
    path = ck.checkpoint_path(out)
    stored = {}
    if path.is_file():
        stored = ck.load(path).overrides
    merged = {**stored, **new}
    return scene_mod.load(scene_file, merged), merged


def _command_line(args, out: Path) -> str:
    """``spectralcells run ...`` as a shell would take it (each word quoted)."""
    import shlex

    words = ["spectralcells", "run", str(args.scene), "--out", str(out)]
    for s in args.set:
        words += ["--set", s]
    words += [flag for flag, on in (("--force", args.force), ("--resume", args.resume)) if on]
    return shlex.join(words)


def _cmd(args) -> int:
    import shlex

    from .checkpoint import RunInterrupted
    from .guards import SimulationDiverged

    scene = scene_mod.load(args.scene, args.set)
    out = output_path(scene, args.out)
    overrides = dict(scene_mod.parse_override(s) for s in args.set)
    if args.resume:
        scene, overrides = resume_scene(args.scene, args.set, out)
    try:
        run_scene(scene, out, force=args.force, progress=not args.no_progress,
                  png=not args.no_png, resume=args.resume, overrides=overrides,
                  command=_command_line(args, out))
    except SimulationDiverged as exc:
        sys.stderr.write(f"spectralcells: run stopped: {exc}\n")
        return 1
    except OSError as exc:   # the file system refused (disk full, permissions): no traceback
        name = f" {exc.filename!r}" if exc.filename else ""
        sys.stderr.write(f"spectralcells: error: cannot write{name}: {exc.strerror or exc}\n")
        return 2
    except RunInterrupted as exc:
        if exc.checkpoint is not None:
            # the run's --set values are in the checkpoint: the scene file and the
            # output name all that --resume needs
            hint = shlex.join(["spectralcells", "run", str(args.scene), "--resume", "--out",
                               str(out)])
            sys.stderr.write(f"spectralcells: {exc}; checkpoint {str(exc.checkpoint)!r} written, "
                             f"continue with: {hint}\n")
        else:
            sys.stderr.write(f"spectralcells: {exc} during relaxation; nothing to resume\n")
        return exc.exit_status
    return 0


def add_parser(sub):
    p = sub.add_parser("run", help="run a scene", description="Run a scene file.")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--out", help="output netCDF path (default: output.path or out/NAME.nc)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene parameter, e.g. --set model.alpha=0.1")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    p.add_argument("--resume", action="store_true",
                   help="continue a stopped run from its checkpoint OUT.ckpt.npz")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-png", action="store_true", help="no PNG snapshot")
    p.set_defaults(func=_cmd)
