"""Shared pieces of the validation scripts: scenes, initial fields, spectral and FD
runs, Fourier interpolation onto a common grid, and the error measures.

Initial fields are the same continuous functions sampled on every grid, so that
refining ``h`` refines the discretisation of one problem. The discs are
``phi = (1 - tanh((r^2 - r0^2) / (2 r0 lam)))/2``, the equilibrium tanh profile near
``r = r0`` written with ``r^2`` (no cone at the centre, unlike ``tanh(r - r0)``) and a
smooth periodic distance ``(L/pi) sin(pi d/L)``: an entire periodic function whose
Fourier spectrum decays exponentially, so spectral convergence is not spoiled by the
initial condition. The monolayer starts from a passively relaxed state computed once
at the paper's spacing and cached (``results/cache``), Fourier-interpolated to other
grids.
"""
from __future__ import annotations

import csv
import math
import pickle
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from spectralcells import scene as scene_mod

HERE = Path(__file__).resolve().parent
SCENES = HERE / "scenes"
RESULTS = HERE / "results"
CACHE = RESULTS / "cache"
H_PAPER = 1.0        # the paper's grid spacing: centre-of-mass errors are in this unit


def write_rows(path, rows, fieldnames=None, lineterminator="\r\n") -> Path:
    """``rows`` (dicts with the same keys, in order; or ``fieldnames``, missing keys
    blank) as a CSV file at ``path``. The validation results keep the csv module's CRLF;
    runs/results/ and the files :func:`append_row` grows end lines with LF."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fieldnames or list(rows[0]),
                           lineterminator=lineterminator)
        w.writeheader()
        w.writerows(rows)
    return path


def median_seconds(fn, reps: int) -> float:
    """The median wall seconds of ``reps`` calls of ``fn``, after one untimed call
    (first-call costs: compilation, page faults, a plan's first execution)."""
    fn()
    ts = []
    for _ in range(reps):
        t0 = _time.perf_counter()
        fn()
        ts.append(_time.perf_counter() - t0)
    return float(np.median(ts))


def append_row(path, row) -> Path:
    """``row`` (a dict) appended to the CSV file at ``path``, the header written with the
    file's first row; lines ended by LF, as the files it grows are. A row whose columns
    are not the file's header is refused (it would shift the file's columns)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    new = not path.exists()
    if not new:
        with open(path, newline="") as fh:
            header = next(csv.reader(fh), [])
        if header and header != list(row):
            raise ValueError(f"{path} has the columns {header}, the row {list(row)}: "
                             "write the row to a new file (--csv)")
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(row), lineterminator="\n")
        if new:
            w.writeheader()
        w.writerow(row)
    return path


def restart(ckpt_path, dt=None):
    """``(scene, sim, state)``: a checkpoint's state restarted at step ``dt`` (``None``:
    the run's own), guards off (the caller steps it with ``sim.evaluate`` and
    ``sim.advance``). A multistep history belongs to the old step, so it is dropped:
    the restart's first step is SBDF1's."""
    from spectralcells import checkpoint as ck
    from spectralcells.simulation import Simulation

    saved = ck.load(Path(ckpt_path))
    st = saved.state
    scene = scene_mod.loads(saved.scene_toml, {} if dt is None else {"time.dt": dt})
    dt = scene.time.dt
    sim = Simulation(scene)
    st.history.levels = []
    st.theta_drift = None
    st.step = int(round(st.time / dt))
    return scene, sim, st


def restart_main(doc, follow, csv_name, argv=None) -> int:
    """The command line of the scripts that restart a stopped run at several steps
    (``validation/range_check.py``, ``spike_check.py``): ``CKPT DT [DT ...] --until T
    [--label TEXT] [--csv PATH]``, each step's rows of ``follow(ckpt, dt, until)``
    appended to the CSV (default ``results/CSV_NAME``)."""
    import argparse

    p = argparse.ArgumentParser(description=doc.split("\n")[0])
    p.add_argument("ckpt")
    p.add_argument("dts", nargs="+", type=float)
    p.add_argument("--until", type=float, required=True, help="time to run to")
    p.add_argument("--csv", default=str(RESULTS / csv_name))
    p.add_argument("--label", default="", help="a run label for the CSV's first column")
    a = p.parse_args(argv)
    for dt in a.dts:
        for r in follow(Path(a.ckpt), dt, a.until):
            append_row(a.csv, {"run": a.label or Path(a.ckpt).name, **r})
    return 0


def cached(path, compute):
    """``compute()``, pickled to ``path`` the first time and read back from it after
    (runs that take minutes: the converged references)."""
    path = Path(path)
    if path.exists():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    value = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump(value, fh)
    return value


def load_scene(name: str, overrides: dict | None = None):
    """A validation scene by name (``validation/scenes/NAME.toml``) with dotted overrides."""
    return scene_mod.load(SCENES / f"{name}.toml", dict(overrides or {}))


# ---------------------------------------------------------------------------------------
# initial fields

def smooth_discs(scene, centres, radii):
    """``(cell, ny, nx)`` smooth periodic discs (module docstring)."""
    ny, nx = scene.domain.shape
    h, lam = scene.domain.spacing, scene.model.lam
    Lx, Ly = scene.domain.size
    x = np.arange(nx) * h
    y = np.arange(ny) * h
    out = np.empty((len(centres), ny, nx))
    for i, ((cx, cy), r0) in enumerate(zip(centres, radii)):     # set-up only
        dx = (Lx / math.pi) * np.sin(math.pi * (x - cx) / Lx)
        dy = (Ly / math.pi) * np.sin(math.pi * (y - cy) / Ly)
        r2 = dx[None, :] ** 2 + dy[:, None] ** 2
        out[i] = 0.5 * (1.0 - np.tanh((r2 - r0 * r0) / (2.0 * r0 * lam)))
    return out


def inward_polarity(centres, size):
    """Each cell's polarity points at the centroid of all centres (0 for a cell on it)."""
    c = np.asarray(centres, float)
    L = np.asarray(size, float)
    d = c.mean(axis=0) - c
    d = (d + 0.5 * L) % L - 0.5 * L
    th = np.arctan2(d[:, 1], d[:, 0])
    th[np.hypot(d[:, 0], d[:, 1]) < 1e-9] = 0.0
    return th


def initial_fields(scene):
    """``(phi0, theta0)`` of a validation scene on its grid."""
    c = scene.cells
    if c.init == "positions":
        radii = c.radii if len(c.radii) == c.count else (c.radii or (0.5 * c.radius,)) * c.count
        return smooth_discs(scene, c.positions, radii), inward_polarity(c.positions, scene.domain.size)
    if c.init == "random":
        phi, theta = relaxed_monolayer(scene)
        return fourier_resample(phi, scene.domain.shape), theta
    raise ValueError(f"validation scenes use cells.init = positions or random, not {c.init!r}")


def relaxed_monolayer(scene):
    """The paper's start (random discs, passive relaxation for ``cells.relax``, random
    polarities from ``seed``) computed once by the spectral solver at the paper's
    spacing with SBDF1, dt = 0.5, and cached."""
    CACHE.mkdir(parents=True, exist_ok=True)
    base = scene.with_overrides({"domain.spacing": H_PAPER, "time.dt": 0.5,
                                 "time.scheme": "sbdf1", "time.duration": 0.0,
                                 "time.output_interval": 0.5})
    key = f"{scene.name}_N{base.cells.count}_L{base.domain.size[0]:g}_seed{base.seed}_relax{base.cells.relax:g}"
    path = CACHE / f"{key}.npz"
    if path.is_file():
        d = np.load(path)
        return d["phi"], d["theta"]
    from spectralcells.simulation import initial_state
    t0 = _time.perf_counter()
    sim, st = initial_state(base)
    phi = sim.grid.irfft2(st.phih)
    np.savez_compressed(path, phi=phi.astype(np.float32), theta=st.theta)
    print(f"  cached relaxed {base.cells.count}-cell state in {path} "
          f"({_time.perf_counter() - t0:.0f} s)", flush=True)
    d = np.load(path)
    return d["phi"], d["theta"]


# ---------------------------------------------------------------------------------------
# Fourier interpolation

def _resample_axis(F, N, axis):
    """Zero-pad or truncate a full (complex FFT) spectrum along ``axis`` to length ``N``.
    An even source's Nyquist mode is split evenly between +-N/2 (its cosine
    interpolant); a truncated target's Nyquist mode is left at zero."""
    n = F.shape[axis]
    if N == n:
        return F
    F = np.moveaxis(F, axis, -1)
    out = np.zeros(F.shape[:-1] + (N,), dtype=complex)
    m = min(n, N)
    half = (m - 1) // 2                      # modes 0..half and -half..-1 are shared
    out[..., : half + 1] = F[..., : half + 1]
    out[..., N - half:] = F[..., n - half:]
    if N > n and n % 2 == 0:
        out[..., n // 2] = 0.5 * F[..., n // 2]
        out[..., N - n // 2] = 0.5 * F[..., n // 2]
    out *= N / n
    return np.moveaxis(out, -1, axis)


def fourier_resample(f, shape):
    """Real periodic samples ``(..., ny, nx)`` -> ``(..., NY, NX)`` through their
    trigonometric interpolant (one field at a time to keep memory small)."""
    f = np.asarray(f, dtype=float)
    if f.shape[-2:] == tuple(shape):
        return f
    flat = f.reshape((-1,) + f.shape[-2:])
    out = np.empty((flat.shape[0],) + tuple(shape))
    for i in range(flat.shape[0]):
        F = np.fft.fft2(flat[i])
        F = _resample_axis(F, shape[0], 0)
        F = _resample_axis(F, shape[1], 1)
        out[i] = np.fft.ifft2(F).real
    return out.reshape(f.shape[:-2] + tuple(shape))


# ---------------------------------------------------------------------------------------
# runs

class Diverged(RuntimeError):
    """A spectral run left ``[-0.5, 1.5]`` or stopped being finite."""


@dataclass
class Run:
    """Frames of one run: ``phi`` list of ``(cell, ny, nx)``, ``com`` list of
    ``(x, y)`` arrays; ``stable`` False when it diverged (``phi`` then empty)."""

    method: str
    scheme: str
    h: float
    dt: float
    times: list = field(default_factory=list)
    phi: list = field(default_factory=list)
    com: list = field(default_factory=list)
    wall: float = math.nan
    duration: float = math.nan
    stable: bool = True
    note: str = ""

    @property
    def wall_per_time(self) -> float:
        return self.wall / self.duration


def run_spectral(scene, phi0, theta0, frames: int = 2) -> Run:
    """The spectral solver from ``(phi0, theta0)``; frames at ``k T/frames``.

    The timed part excludes FFTW planning (one warm-up step runs first)."""
    from spectralcells import physics
    from spectralcells.simulation import Observer, Simulation

    scheme = scene.time.scheme + ("" if scene.model.velocity == "local" else f"/{scene.advection}")
    run = Run("spectral", scheme, scene.domain.spacing, scene.time.dt,
              duration=scene.time.duration)

    class RangeGuard(Observer):
        """The validation's own definition of a diverged run (the solver's guards have
        heuristics of their own): ``phi`` not finite or outside ``[-0.5, 1.5]``."""

        every = 5

        def __call__(self, frame):
            lo, hi = float(frame.phi.min()), float(frame.phi.max())
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo < -0.5 or hi > 1.5:
                raise Diverged(f"phi in [{lo:.3g}, {hi:.3g}] at t = {frame.time:g}")

    class Record(Observer):
        def __init__(self, every):
            self.every = every

        def __call__(self, frame):
            run.times.append(frame.time)
            run.phi.append(np.array(frame.phi_on_box(), copy=True))
            run.com.append(frame.sim.centres(frame.state))

    sim = Simulation(scene)
    warm = sim.state_from_fields(phi0, theta0, np.random.default_rng(scene.seed))
    sim.run(warm, 1)
    every = _frame_every(scene, frames)
    walls = []
    while True:
        run.times, run.phi, run.com = [], [], []
        st = sim.state_from_fields(phi0, theta0, np.random.default_rng(scene.seed))
        t0 = _time.perf_counter()
        try:
            with np.errstate(over="ignore", invalid="ignore"):   # a diverging run
                sim.run(st, scene.steps, [Record(every), RangeGuard()])
        except (Diverged, FloatingPointError) as exc:
            run.stable, run.note, run.phi, run.com = False, str(exc), [], []
        walls.append(_time.perf_counter() - t0)
        if run.stable and not _in_range(run.phi[-1]):     # diverged since the last check
            run.stable, run.note, run.phi, run.com = False, "out of range at the end", [], []
        if not _again(walls, run.stable):
            break
    run.wall = float(np.median(walls))
    return run


def _in_range(phi):
    lo, hi = float(np.min(phi)), float(np.max(phi))
    return math.isfinite(lo) and math.isfinite(hi) and lo >= -0.5 and hi <= 1.5


def _again(walls, stable, min_total=1.0, max_repeats=5):
    """Short runs are repeated (median wall time) until they add up to ``min_total``
    seconds: one timing of a 10 ms run on a shared machine is noise."""
    return stable and sum(walls) < min_total and len(walls) < max_repeats


def run_fd(scene, phi0, theta0, frames: int = 2) -> Run:
    import fd_reference as fd

    run = Run("fd", "heun", scene.domain.spacing, scene.time.dt, duration=scene.time.duration)
    walls = []
    while True:
        t0 = _time.perf_counter()
        try:
            with np.errstate(over="ignore", invalid="ignore"):   # a diverging run
                res = fd.run(scene, phi0, theta0, every=_frame_every(scene, frames),
                             check_every=5)
            run.times = res.time
            run.phi = res.phi
            run.com = list(zip(res.com_x, res.com_y))
            if not _in_range(run.phi[-1]):                  # diverged since the last check
                raise fd.FDDiverged("out of range at the end")
        except fd.FDDiverged as exc:
            run.stable, run.note, run.phi, run.com = False, str(exc), [], []
        walls.append(_time.perf_counter() - t0)
        if not _again(walls, run.stable):
            break
    run.wall = float(np.median(walls))
    return run


def _frame_every(scene, frames):
    steps = scene.steps
    if steps % frames:
        raise ValueError(f"{steps} steps do not split into {frames} frames: pick dt dividing "
                         f"T/{frames} = {scene.time.duration / frames:g}")
    return steps // frames


# ---------------------------------------------------------------------------------------
# errors

def phi_error(run: Run, ref: Run) -> float:
    """Relative L2 error of ``phi`` over all cells at the final time, on the reference's
    grid (Fourier interpolation)."""
    if not run.stable or not run.phi:
        return math.inf
    a = fourier_resample(run.phi[-1], ref.phi[-1].shape[-2:])
    b = ref.phi[-1]
    e = float(np.linalg.norm(a - b) / np.linalg.norm(b))
    return e if math.isfinite(e) else math.inf


def com_error(run: Run, ref: Run, size) -> float:
    """Largest centre-of-mass distance over cells and frames, in units of ``H_PAPER``."""
    if not run.stable or not run.com:
        return math.inf
    Lx, Ly = size
    worst = 0.0
    for (x, y), (xr, yr) in zip(run.com, ref.com):
        dx = (np.asarray(x) - xr + 0.5 * Lx) % Lx - 0.5 * Lx
        dy = (np.asarray(y) - yr + 0.5 * Ly) % Ly - 0.5 * Ly
        worst = max(worst, float(np.max(np.hypot(dx, dy))))
    return worst / H_PAPER if math.isfinite(worst) else math.inf


def order(e_coarse: float, e_fine: float, ratio: float = 2.0) -> float:
    """Observed order ``log(e_coarse/e_fine)/log(ratio)``."""
    if not (e_coarse > 0 and e_fine > 0 and math.isfinite(e_coarse) and math.isfinite(e_fine)):
        return math.nan
    return math.log(e_coarse / e_fine) / math.log(ratio)
