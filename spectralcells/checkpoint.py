"""Checkpoints: everything needed to continue a run bit for bit, written atomically.

A checkpoint is one ``.npz`` file next to the output (``out/NAME.nc`` ->
``out/NAME.ckpt.npz``) holding the :class:`spectralcells.simulation.State`: step,
time, spectra ``phih``, polarity angles ``theta``, the random generator's
``bit_generator.state`` and the multistep scheme's past levels (``History``: SBDF2 and
CNAB2 need them to resume exactly), plus the resolved scene and the FFTW wisdom of the
process that wrote it (so the resumed process plans the same transforms and rounds
the same way), and the ``--set`` overrides the run was started with (so that
``--resume`` needs no ``--set`` repeated). A checkpoint written during the passive relaxation (``phase =
"relax"``) holds the relaxation's state instead, plus the run's generator after
placement and any polarity angles read from ``cells.file``
(:class:`spectralcells.simulation.Relaxation`): a resumed run finishes the relaxation
and then starts the run exactly as an uninterrupted one would.

A SHA-256 ``checksum`` over every array guards against a file damaged after it was
written, and :func:`check_state` checks shapes, dtypes and finiteness against the
scene being resumed before anything is written: a damaged checkpoint is a one-line
error (exit 2) and the output stays as it was.

It is written to a temporary file in the same folder, flushed to disk and moved over
the old one with ``os.replace``: a run killed at any moment (SIGKILL included) leaves
either the previous checkpoint or the new one, never half of one.

Observers: :class:`Checkpointer` writes one every ``output.checkpoint_interval`` time
units (of relaxation or of the run); :class:`StopOnSignal` turns SIGINT/SIGTERM into a
checkpoint at the next step boundary followed by :class:`RunInterrupted`.
"""
from __future__ import annotations

import hashlib
import json
import os
import signal
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .scene import SceneError, flat_items, loads, to_toml
from .simulation import Observer, Relaxation, State
from .timestepping import History, Level

FORMAT = 1

# Keys that may differ between a checkpoint's scene and the scene that resumes it:
# they change how long or how fast the run goes, not the trajectory. Changing
# ``numerics.threads`` or ``planner`` may change FFT rounding (the wisdom stored in the
# checkpoint covers the original plans only), so a resumed run is then no longer
# bit-identical, only equivalent.
RESUMABLE_CHANGES = ("time.duration", "output.checkpoint_interval", "numerics.threads",
                     "numerics.planner", "numerics.wisdom", "output.path")


def checkpoint_path(out) -> Path:
    """``out/NAME.nc`` -> ``out/NAME.ckpt.npz``."""
    out = Path(out)
    return out.with_name(out.stem + ".ckpt.npz")


@dataclass
class Checkpoint:
    """``state``: the run's state, or the relaxation's when ``relaxation`` is set (a
    checkpoint written during relaxation; ``relaxation.state is state``)."""

    scene_toml: str
    state: State
    wisdom: tuple | None = None
    relaxation: Relaxation | None = None
    overrides: dict = field(default_factory=dict)
    # wall seconds the run had computed when this was written, all its legs together
    # (None: a checkpoint of a version that did not record it)
    compute: float | None = None

    @property
    def phase(self) -> str:
        return "run" if self.relaxation is None else "relax"


def _rng_json(rng) -> np.ndarray:
    return np.array(json.dumps(rng.bit_generator.state))


def _rng_from_json(text) -> np.random.Generator:
    rng_state = json.loads(str(text))
    bitgen = getattr(np.random, rng_state["bit_generator"])()
    bitgen.state = rng_state
    return np.random.Generator(bitgen)


def checksum(arrays) -> str:
    """SHA-256 over the names, dtypes, shapes and bytes of ``arrays`` (a mapping),
    ``checksum`` itself left out."""
    h = hashlib.sha256()
    for key in sorted(k for k in arrays if k != "checksum"):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save(path, scene, state: State, relaxation: Relaxation | None = None,
         overrides: dict | None = None, compute: float | None = None) -> Path:
    """Write ``state`` of a run of ``scene`` to ``path`` atomically; returns ``path``.
    ``relaxation``: ``state`` is that of this (unfinished) relaxation; ``overrides``:
    the ``--set`` values ``scene`` was built with; ``compute``: the wall seconds the run
    has taken so far, over all its legs (what a resumed run adds its own to)."""
    path = Path(path)
    arrays = {
        "format": np.int64(FORMAT),
        "step": np.int64(state.step),
        "time": np.float64(state.time),
        "phih": state.phih,
        "theta": np.asarray(state.theta, dtype=float),
        "rng": _rng_json(state.rng),
        "scene_toml": np.array(to_toml(scene)),
        "levels": np.int64(len(state.history.levels)),
        "phase": np.array("run" if relaxation is None else "relax"),
        "overrides": np.array(json.dumps(overrides or {})),
    }
    if compute is not None:
        arrays["compute_s"] = np.float64(compute)
    if relaxation is not None:
        arrays["run_rng"] = _rng_json(relaxation.rng)
        if relaxation.theta is not None:
            arrays["init_theta"] = np.asarray(relaxation.theta, dtype=float)
    if state.theta_drift is not None:
        arrays["theta_drift"] = np.asarray(state.theta_drift, dtype=float)
    if state.velocity is not None:
        arrays["velocity"] = np.asarray(state.velocity, dtype=float)
    if state.origin is not None:
        arrays["origin"] = np.asarray(state.origin, dtype=np.int64)
    for j, lev in enumerate(state.history.levels):
        arrays[f"level{j}_uh"] = lev.uh
        arrays[f"level{j}_Nh"] = lev.Nh
        if lev.vx is not None:
            arrays[f"level{j}_vx"] = lev.vx
            arrays[f"level{j}_vy"] = lev.vy
    try:
        import pyfftw
        for j, w in enumerate(pyfftw.export_wisdom()):
            arrays[f"wisdom{j}"] = np.frombuffer(w, dtype=np.uint8)
    except ImportError:  # pragma: no cover - pyFFTW is a hard dependency
        pass
    arrays["checksum"] = np.array(checksum(arrays))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    _fsync_dir(path.parent)
    return path


def _fsync_dir(folder: Path) -> None:
    try:  # make the rename itself durable (POSIX); harmless where unsupported
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _compute(z) -> float | None:
    return float(z["compute_s"]) if "compute_s" in z.files else None


def compute_of(path) -> float | None:
    """The wall seconds recorded in the checkpoint at ``path`` (:attr:`Checkpoint.compute`)
    without reading its fields; ``None`` where it records none or cannot be read (then
    :func:`load` says why, when the run resumes)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return _compute(z)
    except Exception:
        return None


def load(path) -> Checkpoint:
    """Read a checkpoint; a missing or damaged file is a :class:`SceneError`."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"no checkpoint {str(path)!r} to resume from: run without --resume "
                         "(and with --force to start again)")
    try:
        with np.load(path, allow_pickle=False) as z:
            if int(z["format"]) != FORMAT:
                raise SceneError(f"checkpoint {str(path)!r} has format {int(z['format'])}, "
                                 f"this version reads format {FORMAT}")
            if "checksum" in z.files:      # older checkpoints have none
                stored = str(z["checksum"])
                if checksum({k: z[k] for k in z.files}) != stored:
                    raise SceneError(f"checkpoint {str(path)!r} is damaged (its contents do "
                                     "not match its checksum): start again with --force")
            levels = []
            for j in range(int(z["levels"])):
                vx = z[f"level{j}_vx"] if f"level{j}_vx" in z.files else None
                vy = z[f"level{j}_vy"] if f"level{j}_vy" in z.files else None
                levels.append(Level(z[f"level{j}_uh"], z[f"level{j}_Nh"], vx, vy))
            wisdom = tuple(z[k].tobytes() for k in sorted(
                (k for k in z.files if k.startswith("wisdom")), key=lambda k: int(k[6:])))
            state = State(step=int(z["step"]), time=float(z["time"]), phih=z["phih"],
                          theta=z["theta"], rng=_rng_from_json(z["rng"]),
                          history=History(levels),
                          theta_drift=z["theta_drift"] if "theta_drift" in z.files else None,
                          velocity=z["velocity"] if "velocity" in z.files else None,
                          origin=z["origin"].copy() if "origin" in z.files else None)
            relaxation = None
            phase = str(z["phase"]) if "phase" in z.files else "run"
            if phase == "relax":
                relaxation = Relaxation(state, _rng_from_json(z["run_rng"]),
                                        z["init_theta"] if "init_theta" in z.files else None)
            elif phase != "run":
                raise ValueError(f"unknown phase {phase!r}")
            overrides = json.loads(str(z["overrides"])) if "overrides" in z.files else {}
            if not isinstance(overrides, dict):
                raise ValueError("overrides is not a table")
            return Checkpoint(scene_toml=str(z["scene_toml"]), state=state,
                              wisdom=wisdom or None, relaxation=relaxation,
                              overrides=overrides, compute=_compute(z))
    except SceneError:
        raise
    except Exception as exc:  # zip, key, json, value errors: all mean "damaged"
        raise SceneError(f"checkpoint {str(path)!r} is unreadable ({type(exc).__name__}: "
                         f"{exc}); start again with --force") from None


def differences(scene_toml: str, scene) -> list[tuple[str, object, object]]:
    """``(key, scene's value, checkpoint's value)`` for each parameter of ``scene`` that
    differs from a checkpoint's (its ``scene_toml``) and would change the trajectory:
    not in :data:`RESUMABLE_CHANGES`, not a guard, not the name, and not
    ``numerics.window`` where it grows (:func:`window_growth`)."""
    old = dict(flat_items(loads(scene_toml)))
    new = dict(flat_items(scene))
    grows = window_growth(scene_toml, scene) is not None
    return [(k, new[k], old.get(k)) for k in new
            if k not in RESUMABLE_CHANGES and not k.startswith("guards.")
            and k != "name" and new[k] != old.get(k)
            and not (grows and k == "numerics.window")]


def window_growth(scene_toml: str, scene) -> tuple[float, float] | None:
    """``(old, new)`` ``numerics.window`` where ``scene`` resumes a checkpoint (its
    ``scene_toml``) on larger per-cell windows than the checkpoint's, or on the whole
    box (``new = 0``), else ``None``.

    A run the ``window`` guard stopped (a cell outgrew its window) need not start
    again: every cell's field goes from the checkpoint's windows into larger ones,
    centred on the same points (:func:`grow_windows`). The run is then equivalent to
    one on the larger windows, not bit-identical to it: its earlier part ran on the
    smaller ones (within the guard's tolerance), and the multistep scheme starts
    afresh from the grown state."""
    old = loads(scene_toml).numerics.window
    new = scene.numerics.window
    if old and (not new or new > old):
        return float(old), float(new)
    return None


def growth_text(old: float, new: float) -> str:
    """How :func:`window_growth`'s ``(old, new)`` reads in an output's history and a
    sweep's listing."""
    if not new:
        return f"windows of {old:g} grown to the whole box"
    return f"windows grown from {old:g} to {new:g}"


def grow_windows(ckpt: Checkpoint, sim) -> Checkpoint:
    """``ckpt`` on the windows of ``sim`` (:func:`window_growth`): each cell's field
    embedded in its larger window (:meth:`spectralcells.windows.Windows.embed`), the
    origins moved with it, or on the whole box
    (:meth:`spectralcells.geometry.BoxGeometry.embed`). The scheme's past levels are
    dropped, so that the next step is its start-up step, as at the start of a run: they
    are spectra of the old windows, and the explicit rates in them do not vanish at the
    old edge (adhesion acts where a cell's field is zero), so no embedding gives them
    exactly. The polarity, the generator and the cell velocities of the coupling do not
    depend on the windows and are kept."""
    from .simulation import spectra
    from .windows import window_grid

    old = loads(ckpt.scene_toml).numerics.window
    old_grid = window_grid(sim.grid, old)

    def grown(state: State) -> State:
        phi, origin = sim.geometry.embed(old_grid.irfft2(state.phih), state.origin)
        # the Nyquist modes zero, as every step and every start leaves them
        return replace(state, phih=spectra(sim.cell_grid, phi), origin=origin,
                       history=History())

    state = grown(ckpt.state)
    relaxation = ckpt.relaxation
    if relaxation is not None:
        relaxation = replace(relaxation, state=state)
    return replace(ckpt, state=state, relaxation=relaxation, wisdom=None)


def check_compatible(ckpt: Checkpoint, scene, path) -> None:
    """A resumed run must continue the same trajectory: every parameter except those in
    :data:`RESUMABLE_CHANGES` must equal the checkpoint's, but for windows that grow
    (:func:`window_growth`)."""
    diff = differences(ckpt.scene_toml, scene)
    if diff:
        k, new, old = diff[0]
        raise SceneError(f"cannot resume from {str(path)!r}: {k} = {new!r} differs from the "
                         f"checkpoint's {old!r} (only {', '.join(RESUMABLE_CHANGES)}, "
                         "guards.* and name may change on --resume, and numerics.window "
                         "may grow)")
    st = ckpt.state
    if ckpt.relaxation is None and st.step > scene.steps:
        raise SceneError(f"cannot resume from {str(path)!r}: its time {st.time:g} is beyond "
                         f"time.duration = {scene.time.duration:g}")


def check_state(ckpt: Checkpoint, sim, path) -> None:
    """The arrays of ``ckpt`` fit the simulation ``sim`` that resumes it: shapes and
    dtypes of its grid, cell count and scheme, and finite values (a NaN would
    otherwise surface steps later as a guard blaming ``time.dt``). Raises
    :class:`SceneError`, before anything is written."""
    st = ckpt.state
    n = sim.n
    fshape = (n,) + sim.cell_grid.fshape
    cdtype = np.dtype(sim.cell_grid.cdtype)

    def bad(what):
        raise SceneError(f"checkpoint {str(path)!r} is damaged: {what}; start again with --force")

    def spectrum(name, a):
        if not isinstance(a, np.ndarray) or a.shape != fshape:
            bad(f"{name} has shape {getattr(a, 'shape', None)}, the scene needs {fshape}")
        if a.dtype != cdtype:
            bad(f"{name} has dtype {a.dtype}, the scene needs {cdtype}")
        if not np.isfinite(a).all():
            bad(f"{name} holds NaN or Inf")

    def real(name, a, shape, kind="f"):
        if a is None:
            return
        a = np.asarray(a)
        if shape is not None and a.shape != shape:
            bad(f"{name} has shape {a.shape}, the scene needs {shape}")
        if a.dtype.kind != kind:
            bad(f"{name} has dtype {a.dtype}, expected {'float' if kind == 'f' else 'integer'}")
        if kind == "f" and not np.isfinite(a).all():
            bad(f"{name} holds NaN or Inf")

    if st.step < 0 or not np.isfinite(st.time):
        bad(f"step {st.step}, time {st.time}")
    spectrum("phih", st.phih)
    real("theta", st.theta, (n,))
    real("theta_drift", st.theta_drift, (n,))
    real("velocity", st.velocity, None)
    try:
        sim.geometry.check_origin(st.origin, n)
    except ValueError as exc:
        bad(str(exc))
    limit = sim.integrator.stored_levels
    if len(st.history.levels) > limit:
        bad(f"it holds {len(st.history.levels)} past levels, time.scheme keeps {limit}")
    for j, lev in enumerate(st.history.levels):
        spectrum(f"level{j}_uh", lev.uh)
        spectrum(f"level{j}_Nh", lev.Nh)
        # per cell, or fields with model.velocity = "local": only their values
        real(f"level{j}_vx", lev.vx, None)
        real(f"level{j}_vy", lev.vy, None)
    if ckpt.relaxation is not None and ckpt.relaxation.theta is not None:
        real("init_theta", ckpt.relaxation.theta, (n,))


def import_wisdom(wisdom, use_cache: bool = True) -> None:
    """Load the writer's FFTW wisdom before any plan is built, so plans match."""
    if not wisdom:
        return
    import pyfftw
    from . import grid

    if use_cache:
        grid.load_wisdom()        # the user's cache first; the checkpoint's wins
    pyfftw.import_wisdom(wisdom)


# ---------------------------------------------------------------------------------------
# observers

class Checkpointer(Observer):
    """Writes a checkpoint every ``every`` steps (``every = 0``: never periodically).

    ``guard`` (a :class:`spectralcells.guards.DivergenceGuard`) is run on the frame
    first, so that a checkpoint never holds a state that a guard would reject.
    ``skip_step`` is a step already checkpointed (the one a resumed run starts from).
    ``relaxation``: the frames are those of this relaxation (saved with it).
    ``compute``: a function giving the wall seconds the run has taken so far, all its
    legs (:attr:`Checkpoint.compute`), recorded with each checkpoint."""

    def __init__(self, path, scene, every: int, guard=None, skip_step: int | None = None,
                 relaxation: Relaxation | None = None, overrides: dict | None = None,
                 compute=None):
        self.path = Path(path)
        self.scene = scene
        self.every = every if every > 0 else 1 << 62
        self.guard = guard
        self.last_step = skip_step
        self.relaxation = relaxation
        self.overrides = overrides or {}
        self.compute = compute

    def __call__(self, frame):
        self.save(frame)

    def save(self, frame) -> None:
        if frame.step == self.last_step:
            return
        if self.guard is not None:
            self.guard.check(frame)
        save(self.path, self.scene, frame.state, self.relaxation, self.overrides,
             compute=self.compute() if self.compute is not None else None)
        self.last_step = frame.step


class RunInterrupted(Exception):
    """SIGINT or SIGTERM arrived; a checkpoint of the current step was written."""

    def __init__(self, signum: int, time: float, checkpoint: Path | None):
        name = signal.Signals(signum).name
        super().__init__(f"interrupted by {name} at t = {time:g}")
        self.signum, self.time, self.checkpoint = signum, time, checkpoint

    @property
    def exit_status(self) -> int:
        return 128 + self.signum     # the shell's convention: 130 for SIGINT, 143 for SIGTERM


class StopOnSignal(Observer):
    """Turns SIGINT/SIGTERM, or the appearance of ``stop_file``, into a clean stop at
    the next step boundary (the next tenth step for the file).

    The signal handler only records the signal: the state is consistent between steps
    only, so the observer (called every step, at the cost of one comparison) writes the
    checkpoint through ``checkpointer`` and raises :class:`RunInterrupted`. A second
    signal before that stops at once (``KeyboardInterrupt``). Handlers are installed
    by :meth:`start` and restored by :meth:`finish`, and only in the main thread
    (signals cannot be caught elsewhere; a run in a worker thread keeps the defaults).
    """

    every = 1
    SIGNALS = (signal.SIGINT, signal.SIGTERM)
    # steps between looks for the stop file (a stat: about a microsecond)
    STOP_FILE_EVERY = 10

    def __init__(self, checkpointer: Checkpointer | None = None, stop_file=None):
        self.checkpointer = checkpointer
        # a file whose appearance asks for the same stop as SIGTERM: a run in a worker
        # thread or on another machine (a sweep's) cannot be signalled
        self.stop_file = None if stop_file is None else Path(stop_file)
        self.received = None
        self._old = {}
        self._owned = False

    def save_with(self, checkpointer: Checkpointer | None) -> None:
        """The checkpointer a signal saves through from now on (a run's relaxation and
        its stepping have one each; ``None``: none)."""
        self.checkpointer = checkpointer

    # Usable as a context manager around a whole run (relaxation, set-up and stepping),
    # or installed by start/finish around one ``Simulation.run``.
    def __enter__(self):
        self.install()
        return self

    def __exit__(self, *exc):
        self.restore()

    def _handler(self, signum, frame):
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signum

    def install(self) -> None:
        if self._old or threading.current_thread() is not threading.main_thread():
            return
        for s in self.SIGNALS:
            self._old[s] = signal.signal(s, self._handler)

    def restore(self) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}

    def start(self, sim, state, total_steps):
        self._owned = not self._old
        if self._owned:
            self.install()

    def __call__(self, frame):
        if self.received is None:
            if self.stop_file is None or frame.step % self.STOP_FILE_EVERY \
                    or not self.stop_file.exists():
                return
            self.received = signal.SIGTERM
        path = None
        if self.checkpointer is not None:
            self.checkpointer.save(frame)
            path = self.checkpointer.path
        raise RunInterrupted(self.received, frame.time, path)

    def finish(self, sim, state):
        if self._owned:
            self.restore()
            self._owned = False
