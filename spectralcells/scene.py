"""Scene files: validated, immutable run parameters.

A scene is a TOML file whose sections map one-to-one onto the frozen dataclasses
below. Everything a user can get wrong is checked here, before any array is
allocated, and reported as a :class:`SceneError` whose message names the key and
says how to fix it. Defaults are the parameters of Zhang et al. (2020), section 2.4.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

from ._toml import tomllib

SCHEMES = ("sbdf1", "sbdf2", "cnab2")


class SceneError(ValueError):
    """Invalid user input. The CLI prints the message on one line and exits 2."""


@dataclass(frozen=True)
class Domain:
    """Periodic box of physical size ``size = (Lx, Ly)`` sampled with spacing ``h``."""

    size: tuple[float, float] = (108.0, 108.0)
    spacing: float = 1.0

    @property
    def shape(self) -> tuple[int, int]:
        """Grid points ``(ny, nx)``, the order of the last two array axes."""
        return (round(self.size[1] / self.spacing), round(self.size[0] / self.spacing))


@dataclass(frozen=True)
class Time:
    """Stepping. ``max_displacement``: with ``model.velocity = "local"``, the farthest
    ``dt |v|`` (length units; ``|v|`` the largest pointwise speed on the cells'
    supports) that one step of the explicit pointwise advection may carry a point; a
    step beyond it is taken as ``m = ceil(dt |v| / max_displacement)`` sub-steps of
    ``dt / m`` (:meth:`spectralcells.simulation.Simulation.advance`). The explicit
    advection has a stability limit of its own, on the speed and not on the grid,
    which squeezed cells pass at strong activity (docs/numerics.md, "Sub-steps");
    0 (default) never sub-steps."""

    dt: float = 0.25
    duration: float = 30000.0
    scheme: str = "sbdf1"
    output_interval: float = 50.0
    max_displacement: float = 0.0


@dataclass(frozen=True)
class Cells:
    """Initial configuration.

    ``init``: ``"random"`` (discs of radius ``R/2`` at random centres more than
    ``min_distance`` (default ``R``) apart, the paper's start), ``"positions"``
    (given ``positions`` and ``radii``) or ``"file"`` (last frame of ``file``).
    ``relax`` is the duration of passive relaxation before time 0, in steps of
    ``relax_dt`` (0, the default: ``time.dt``). The relaxation is passive and smooth,
    so it may take a larger step than an active run needs: at strong activity on a
    fine grid it would otherwise be half of a run's cost (docs/numerics.md,
    "The relaxation's step").
    """

    count: int = 233
    radius: float = 4.0
    init: str = "random"
    relax: float = 2000.0
    relax_dt: float = 0.0
    positions: tuple[tuple[float, float], ...] = ()
    radii: tuple[float, ...] = ()
    profile: str = "tanh"
    min_distance: float = 0.0
    file: str = ""


@dataclass(frozen=True)
class Polarity:
    mode: str = "shape"
    J_pol: float = 0.1
    D_pol: float = 0.005


@dataclass(frozen=True)
class Model:
    """Coefficients of the free energy and active forces (paper eqs. 1-12)."""

    lam: float = 1.5
    gamma: float = 0.055
    kappa: float = 0.4
    mu: float = 6.0
    xi: float = 1.0
    omega: float = 0.005
    zeta: float = 0.02
    alpha: float = 0.05
    velocity: str = "cell"
    polarity: Polarity = field(default_factory=Polarity)


@dataclass(frozen=True)
class Numerics:
    """How the equations are solved; none of these change the model.

    ``adhesion``: ``"implicit"`` (default, unconditionally stable rank-one solve) or
    ``"explicit"`` (kept to demonstrate why). ``advection``: ``"translate"`` moves each
    cell rigidly by an exact Fourier shift (cell formulation only), ``"explicit"``
    evaluates ``v . grad phi`` with the other explicit terms, ``"auto"`` picks the
    first where it applies. ``coupling``: ``"explicit"`` evaluates the cell velocities
    from the forces at the start of the step, ``"implicit"`` solves the
    backward-Euler-linearised rigid-body motion of overlapping cells
    (:mod:`spectralcells.coupling`; cell formulation, ``kappa != 0``). ``window``: 0
    (default) puts every cell on the whole box; a length ``W > 0`` puts each cell on a
    ``W x W`` periodic window that follows it (:mod:`spectralcells.windows`), so the
    step costs cells x ``W^2`` instead of cells x box, linear in the cells at fixed
    packing; adhesion is then explicit. ``W`` must hold a cell with room for its
    interface tails to decay: 32 at the paper's parameters (docs/performance.md).
    ``stabiliser``: ``S >= 0`` (per time unit) moved from the explicit to the implicit
    side of the scheme (:mod:`spectralcells.timestepping`), which lifts the step limit of
    the stiff explicit terms (area constraint, repulsion) at the price of an error ``S``
    times the scheme's extrapolation error; 0 (default) is the plain scheme.
    """

    threads: int = 1
    adhesion: str = "implicit"
    advection: str = "auto"
    coupling: str = "implicit"
    planner: str = "measure"
    wisdom: bool = True
    dtype: str = "float64"
    window: float = 0.0
    stabiliser: float = 0.0


@dataclass(frozen=True)
class Output:
    """What goes to the netCDF file. ``field_every = k`` writes ``phi`` on every k-th
    output time only (the per-cell series are written on all of them). ``contacts``:
    record the neighbour graph at every output time (:mod:`spectralcells.contacts`),
    the pairs whose contact length is at least ``contact_min``."""

    path: str = ""
    fields: bool = True
    field_every: int = 1
    dtype: str = "float32"
    compress: bool = True
    checkpoint_interval: float = 500.0
    contacts: bool = True
    contact_min: float = 0.05


@dataclass(frozen=True)
class Guards:
    """Consistency checks run during a run (:mod:`spectralcells.guards`); they never
    change the trajectory. ``every``: steps between checks (0 switches them off);
    ``phi_min``/``phi_max``: allowed range of every field; ``area_min``/``area_max``:
    allowed ``A_i / (pi R^2)``; ``leak``: largest fraction of a cell's ``int phi^2``
    where ``phi < 1/2``; ``grid_scale``: largest ratio of the power per mode near the
    Nyquist wavenumber to that of the shell below it; ``ringing``: largest median
    step-to-step jitter of the cell velocities; ``spike``: largest change of one cell's
    velocity in one step, in units of the median cell speed (checked every step);
    ``window_edge``: with per-cell windows, largest fraction of a cell's ``int phi^2``
    within two points of its window's edge; ``accuracy``: largest step error, relative
    L2 of ``phi`` per unit time, measured by step doubling every ``accuracy_every``
    steps (0 switches that check off; :mod:`spectralcells.accuracy`)."""

    every: int = 20
    phi_min: float = -0.5
    phi_max: float = 1.5
    area_min: float = 0.2
    area_max: float = 1.2
    leak: float = 0.5
    grid_scale: float = 1.5
    ringing: float = 0.25
    spike: float = 15.0
    window_edge: float = 0.01
    accuracy: float = 0.06
    accuracy_every: int = 200


@dataclass(frozen=True)
class Scene:
    domain: Domain = field(default_factory=Domain)
    time: Time = field(default_factory=Time)
    cells: Cells = field(default_factory=Cells)
    model: Model = field(default_factory=Model)
    numerics: Numerics = field(default_factory=Numerics)
    output: Output = field(default_factory=Output)
    guards: Guards = field(default_factory=Guards)
    seed: int = 0
    name: str = "scene"

    # -- derived quantities used everywhere -------------------------------------------
    @property
    def steps(self) -> int:
        return round(self.time.duration / self.time.dt)

    @property
    def relax_dt(self) -> float:
        """The relaxation's step: ``cells.relax_dt``, or ``time.dt`` where it is 0."""
        return self.cells.relax_dt or self.time.dt

    @property
    def relax_steps(self) -> int:
        return round(self.cells.relax / self.relax_dt)

    def relaxation_scene(self) -> "Scene":
        """This scene as its passive relaxation steps it: ``time.dt`` is the
        relaxation's step (everything built from a scene, integrator, implicit
        coupling, checkpoint interval and guards, then follows it)."""
        if self.relax_dt == self.time.dt:
            return self
        return replace(self, time=replace(self.time, dt=self.relax_dt))

    @property
    def output_every(self) -> int:
        return round(self.time.output_interval / self.time.dt)

    @property
    def checkpoint_every(self) -> int:
        """Steps between checkpoints (0: none but the final and interrupt ones). The
        interval is rounded to whole steps: it does not change the trajectory."""
        ci = self.output.checkpoint_interval
        return max(1, round(ci / self.time.dt)) if ci > 0 else 0

    @property
    def advection(self) -> str:
        a = self.numerics.advection
        if a == "auto":
            return "translate" if self.model.velocity == "cell" else "explicit"
        return a

    def with_overrides(self, overrides: dict[str, Any]) -> "Scene":
        """A new validated scene with dotted keys replaced (``{"model.alpha": 0.1}``)."""
        data = to_dict(self)
        for key, value in overrides.items():
            _set_dotted(data, key, value)
        return from_dict(data, name=self.name)


# ---------------------------------------------------------------------------------------
# loading

def load(path: str | Path, overrides: list[str] | dict[str, Any] | None = None) -> Scene:
    """Read a TOML scene file, apply ``--set`` style overrides, validate."""
    path = Path(path)
    return loads(read_text(path, "scene file"), overrides, name=path.stem)


def read_text(path: Path, what: str) -> str:
    """The UTF-8 text of the TOML file ``path`` (``what``: "scene file", "sweep file"),
    with a message that says what is wrong with it otherwise."""
    path = Path(path)
    if path.is_dir():
        raise SceneError(f"{what} {str(path)!r} is a directory, not a TOML file")
    if not path.is_file():
        raise SceneError(f"{what} {str(path)!r} does not exist")
    try:
        # TOML is UTF-8 by definition: read it so whatever the locale
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{what} {str(path)!r} is not UTF-8 text (byte "
                         f"0x{exc.object[exc.start]:02x} at offset {exc.start}): TOML files "
                         "must be saved as UTF-8") from None
    except OSError as exc:
        raise SceneError(f"cannot read {what} {str(path)!r}: {exc.strerror}") from None


def loads(text: str, overrides: list[str] | dict[str, Any] | None = None,
          name: str = "scene") -> Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene is not valid TOML: {exc}") from None
    if isinstance(overrides, dict):
        items = list(overrides.items())
    else:
        items = [parse_override(s) for s in (overrides or [])]
    for key, value in items:
        _set_dotted(data, key, value)
    if "name" in data:
        if not isinstance(data["name"], str):
            raise SceneError(f"name must be a string, got {data['name']!r}")
        name = data.pop("name")
    return from_dict(data, name=name)


def parse_override(text: str) -> tuple[str, Any]:
    """``"model.alpha=0.1"`` -> ``("model.alpha", 0.1)``; the value is read as TOML,
    and as a bare string when it is not valid TOML (``mode=velocity``)."""
    if "=" not in text:
        raise SceneError(f"--set {text!r}: expected section.key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise SceneError(f"--set {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def _set_dotted(data: dict, key: str, value: Any) -> None:
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            raise SceneError(f"--set {key}: {p!r} is not a section")
        node = nxt
    node[parts[-1]] = value


def from_dict(data: dict, name: str = "scene") -> Scene:
    data = dict(data)
    data.pop("name", None)
    scene = _build(Scene, data, prefix="")
    scene = replace(scene, name=name)
    validate(scene)
    return scene


def _build(cls, data: Any, prefix: str):
    if not isinstance(data, dict):
        raise SceneError(f"{prefix.rstrip('.') or 'scene'} must be a table, got {data!r}")
    hints = get_type_hints(cls)
    known = {f.name for f in fields(cls)}
    for key in data:
        if key not in known:
            options = ", ".join(sorted(known))
            raise SceneError(f"unknown key {prefix}{key} (known keys here: {options})")
    kwargs = {}
    for f in fields(cls):
        if f.name not in data:
            continue
        kwargs[f.name] = _coerce(hints[f.name], data[f.name], prefix + f.name)
    return cls(**kwargs)


def _coerce(tp, value, key):
    if is_dataclass(tp):
        return _build(tp, value, key + ".")
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{key} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise SceneError(f"{key} must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{key} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(f"{key} must be finite, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise SceneError(f"{key} must be a string, got {value!r}")
        return value
    if get_origin(tp) is tuple:
        args = get_args(tp)
        if key.endswith("size") and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value, value]  # a square box may be given as one number
        if key.endswith("radii") and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise SceneError(f"{key} must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise SceneError(f"{key} must have {len(args)} entries, got {value!r}")
        return tuple(_coerce(a, v, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    raise TypeError(f"unsupported field type {tp} for {key}")  # programming error


# ---------------------------------------------------------------------------------------
# validation

def _check(cond: bool, msg: str) -> None:
    if not cond:
        raise SceneError(msg)


def _multiple(value: float, dt: float) -> bool:
    n = value / dt
    if not math.isfinite(n):
        return False
    return abs(n - round(n)) < 1e-6 * max(1.0, abs(n))


def check_output_interval(s: Scene) -> None:
    """Refuse an output interval that does not divide the duration: frames are written
    every ``time.output_interval`` from t = 0, so the final state would never be written
    (the last frame of 500 time units every 3 is t = 498). Checked by ``run`` and
    ``sweep`` before anything is written, like every scene error; not by
    :func:`validate`, since a scene that only drives a :class:`Simulation` writes no
    frames (a checkpoint interval may stay non-dividing: the end state is always
    checkpointed)."""
    t = s.time
    if t.duration > 0:
        _check(_multiple(t.duration, t.output_interval),
               f"time.output_interval = {t.output_interval:g} does not divide time.duration = "
               f"{t.duration:g}, so the final state would never be written: use an interval "
               f"that divides it{_divisor_hint(t)}")


def _divisor_hint(t: Time) -> str:
    """", e.g. 2.5": the largest output interval below the given one that divides the
    duration in whole steps (empty when none is found quickly)."""
    steps, every = round(t.duration / t.dt), round(t.output_interval / t.dt)
    for k in range(min(every, steps), max(0, every - 100000), -1):
        if steps % k == 0:
            return f", e.g. {k * t.dt:g}"
    return ""


# Sanity bounds: far beyond any real run, they turn absurd input (a 1e300 box, 1e-300
# time step) into a message instead of an allocation failure or an endless loop.
MAX_STEPS = 10 ** 12
MAX_GRID_POINTS = 2 ** 16        # per axis
MAX_FIELD_POINTS = 2 ** 31       # cells x ny x nx
MAX_THREADS = 1024


def validate(s: Scene) -> None:
    d, t, c, m, p, nu, o = s.domain, s.time, s.cells, s.model, s.model.polarity, s.numerics, s.output
    _check(bool(s.name) and s.name not in (".", "..") and not any(ch in s.name for ch in "/\\\0"),
           f"name {s.name!r} must be a plain file name (it names the output out/NAME.nc): "
           "no path separators")
    _check(s.seed >= 0, f"seed must be >= 0, got {s.seed}")
    Lx, Ly = d.size
    _check(Lx > 0 and Ly > 0, f"domain.size must be positive, got {list(d.size)}")
    _check(d.spacing > 0, f"domain.spacing must be positive, got {d.spacing}")
    for L, axis in ((Lx, "x"), (Ly, "y")):
        _check(L / d.spacing <= MAX_GRID_POINTS,
               f"domain.size {axis} = {L:g} over domain.spacing = {d.spacing:g} gives more than "
               f"{MAX_GRID_POINTS} grid points: enlarge domain.spacing or shrink domain.size")
        _check(_multiple(L, d.spacing),
               f"domain.size {axis} = {L} is not a multiple of domain.spacing = {d.spacing}")
    ny, nx = d.shape
    _check(nx >= 8 and ny >= 8, f"domain grid {nx}x{ny} is too small: need at least 8 points per axis")
    # each cell's field lives on the box, or on its window (numerics.window > 0)
    fy, fx = (ny, nx) if not nu.window > 0 else (round(nu.window / d.spacing),) * 2
    _check(c.count * fx * fy <= MAX_FIELD_POINTS,
           f"cells.count = {c.count} fields of {fx}x{fy} points are more than "
           f"{MAX_FIELD_POINTS} values: reduce cells.count or the grid"
           + ("" if nu.window > 0 else ", or put each cell on a window (numerics.window)"))

    _check(t.dt > 0, f"time.dt must be positive, got {t.dt}")
    _check(math.isfinite(c.relax_dt) and c.relax_dt >= 0,
           f"cells.relax_dt must be a finite number >= 0 (0: time.dt), got {c.relax_dt}")
    # the relaxation's step and the name a message gives it
    rdt, rkey = (c.relax_dt, "cells.relax_dt") if c.relax_dt else (t.dt, "time.dt")
    for key, value, step, name in (("time.duration", t.duration, t.dt, "time.dt"),
                                   ("cells.relax", c.relax, rdt, rkey)):
        _check(value / step <= MAX_STEPS,
               f"{key} = {value:g} is more than {MAX_STEPS:.0e} steps of {name} = {step:g}")
    _check(t.duration >= 0, f"time.duration must be >= 0, got {t.duration}")
    _check(t.output_interval > 0, f"time.output_interval must be positive, got {t.output_interval}")
    _check(t.output_interval >= t.dt * (1 - 1e-6),
           f"time.output_interval = {t.output_interval:g} is shorter than time.dt = {t.dt:g}")
    for key, value in (("time.duration", t.duration), ("time.output_interval", t.output_interval)):
        _check(_multiple(value, t.dt), f"{key} = {value} is not a multiple of time.dt = {t.dt}")
    _check(_multiple(c.relax, rdt), f"cells.relax = {c.relax} is not a multiple of {rkey} = {rdt}")
    _check(t.scheme.lower() in SCHEMES,
           f"time.scheme {t.scheme!r} is not one of {', '.join(SCHEMES)}")
    _check(math.isfinite(t.max_displacement) and t.max_displacement >= 0,
           f"time.max_displacement must be a finite number >= 0, got {t.max_displacement}")
    _check(t.max_displacement == 0 or m.velocity == "local",
           f"time.max_displacement = {t.max_displacement:g} sub-steps the local "
           "formulation's pointwise advection (model.velocity = 'local'); rigid cells "
           "move by an exact translation and need no such limit: leave "
           "time.max_displacement at 0")
    _check(c.relax >= 0, f"cells.relax must be >= 0, got {c.relax}")

    _check(c.count >= 1, f"cells.count must be at least 1, got {c.count}")
    _check(c.radius > 0, f"cells.radius must be positive, got {c.radius}")
    _check(2 * c.radius < min(Lx, Ly),
           f"cells.radius={c.radius:g} does not fit a {Lx:g}x{Ly:g} domain "
           f"(need 2*radius < {min(Lx, Ly):g})")
    _check(c.init in ("random", "positions", "file"),
           f"cells.init {c.init!r} is not one of random, positions, file")
    _check(c.profile in ("tanh", "sharp"), f"cells.profile {c.profile!r} is not one of tanh, sharp")
    _check(c.min_distance >= 0, f"cells.min_distance must be >= 0, got {c.min_distance}")
    if c.init == "positions":
        _check(len(c.positions) == c.count,
               f"cells.positions has {len(c.positions)} entries but cells.count = {c.count}")
        _check(len(c.radii) in (0, 1, c.count),
               f"cells.radii must have 1 or cells.count = {c.count} entries, got {len(c.radii)}")
        _check(all(r > 0 for r in c.radii), "cells.radii must be positive")
    if c.init == "file":
        _check(bool(c.file), "cells.init = 'file' needs cells.file = 'PATH.nc'")

    for key, value in (("lam", m.lam), ("gamma", m.gamma), ("xi", m.xi)):
        _check(value > 0, f"model.{key} must be positive, got {value}")
    for key, value in (("kappa", m.kappa), ("mu", m.mu), ("omega", m.omega), ("alpha", m.alpha)):
        _check(value >= 0, f"model.{key} must be >= 0, got {value}")
    _check(m.omega < m.gamma,
           f"model.omega = {m.omega} must be smaller than model.gamma = {m.gamma}: otherwise the "
           "interface energy of two touching cells is negative and the model is ill-posed")
    _check(m.velocity in ("cell", "local"), f"model.velocity {m.velocity!r} is not one of cell, local")
    _check(p.mode in ("velocity", "shape", "brownian"),
           f"model.polarity.mode {p.mode!r} is not one of velocity, shape, brownian")
    _check(p.J_pol >= 0, f"model.polarity.J_pol must be >= 0, got {p.J_pol}")
    _check(p.D_pol >= 0, f"model.polarity.D_pol must be >= 0, got {p.D_pol}")

    _check(1 <= nu.threads <= MAX_THREADS,
           f"numerics.threads must be between 1 and {MAX_THREADS}, got {nu.threads}")
    _check(nu.adhesion in ("implicit", "explicit"),
           f"numerics.adhesion {nu.adhesion!r} is not one of implicit, explicit")
    _check(nu.coupling in ("explicit", "implicit"),
           f"numerics.coupling {nu.coupling!r} is not one of explicit, implicit")
    _check(nu.advection in ("auto", "translate", "explicit"),
           f"numerics.advection {nu.advection!r} is not one of auto, translate, explicit")
    _check(not (nu.advection == "translate" and m.velocity == "local"),
           "numerics.advection = 'translate' needs model.velocity = 'cell' (local velocities "
           "are not rigid translations)")
    _check(math.isfinite(nu.stabiliser) and nu.stabiliser >= 0,
           f"numerics.stabiliser must be a finite number >= 0, got {nu.stabiliser}")
    _check(nu.planner in ("estimate", "measure"),
           f"numerics.planner {nu.planner!r} is not one of estimate, measure")
    _check(nu.dtype in ("float64", "float32"), f"numerics.dtype {nu.dtype!r} is not float64 or float32")
    if nu.window:
        _check(nu.window > 0, f"numerics.window must be > 0 (0: whole box), got {nu.window}")
        _check(nu.window <= min(Lx, Ly),
               f"numerics.window = {nu.window:g} is larger than the box {Lx:g}x{Ly:g} "
               "(0 puts every cell on the whole box)")
        # SBDF2 in the local formulation on windows that leave a gap narrower than a
        # cell between a window and its periodic image diverged in every layer measured
        # (cells at random over the box, R = 4: gaps 0-9 on boxes of 32-60, at dt = 1,
        # 0.5 and 0.25); gaps of 10 and more ran, as did SBDF1, rigid cells at gap 0 and
        # clusters placed inside the box: docs/reliability.md, "Windows nearly the size
        # of the box"
        gap = min(Lx, Ly) - nu.window
        layer = m.velocity == "local" and c.init == "random"
        _check(t.scheme != "sbdf2" or not layer or gap >= 2 * c.radius + 2 * d.spacing,
               f"numerics.window = {nu.window:g} leaves a gap of {gap:g} between a window "
               f"and its periodic image on the {Lx:g}x{Ly:g} box, narrower than a cell "
               f"(2 R + 2 h = {2 * c.radius + 2 * d.spacing:g}): SBDF2 in the local "
               f"formulation diverges on such windows whatever time.dt; use "
               f"numerics.window <= {min(Lx, Ly) - 2 * c.radius - 2 * d.spacing:g}, or the "
               "whole box (numerics.window = 0), which costs about the same here")
        _check(nu.window >= 4 * c.radius,
               f"numerics.window = {nu.window:g} cannot hold a cell of radius {c.radius:g} "
               f"and its interface: use at least {4 * c.radius:g}; {8 * c.radius:g} (8 R) "
               "is recommended")

    _check(o.field_every >= 1, f"output.field_every must be >= 1, got {o.field_every}")
    _check(o.contact_min > 0, f"output.contact_min must be > 0, got {o.contact_min}")
    _check(o.dtype in ("float32", "float64"), f"output.dtype {o.dtype!r} is not float32 or float64")
    _check(o.checkpoint_interval >= 0,
           f"output.checkpoint_interval must be >= 0 (0: no periodic checkpoints), got "
           f"{o.checkpoint_interval}")

    gd = s.guards
    _check(gd.every >= 0, f"guards.every must be >= 0 (0 switches the guards off), got {gd.every}")
    _check(gd.phi_min < gd.phi_max,
           f"guards.phi_min = {gd.phi_min} must be smaller than guards.phi_max = {gd.phi_max}")
    _check(0 <= gd.area_min < 1 < gd.area_max,
           f"guards.area_min = {gd.area_min} and guards.area_max = {gd.area_max} must satisfy "
           "0 <= area_min < 1 < area_max (fractions of pi R^2)")
    _check(0 < gd.leak <= 1, f"guards.leak must be in (0, 1], got {gd.leak}")
    _check(gd.grid_scale > 0, f"guards.grid_scale must be positive, got {gd.grid_scale}")
    _check(gd.ringing > 0, f"guards.ringing must be positive, got {gd.ringing}")
    _check(gd.spike > 0, f"guards.spike must be positive, got {gd.spike}")
    _check(0 < gd.window_edge <= 1,
           f"guards.window_edge must be in (0, 1], got {gd.window_edge}")
    _check(gd.accuracy > 0, f"guards.accuracy must be positive, got {gd.accuracy}")
    _check(gd.accuracy_every >= 0, f"guards.accuracy_every must be >= 0 (0 switches the "
           f"accuracy check off), got {gd.accuracy_every}")


# ---------------------------------------------------------------------------------------
# writing back

def to_dict(obj) -> dict:
    out = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if is_dataclass(v):
            out[f.name] = to_dict(v)
        elif isinstance(v, tuple):
            out[f.name] = [list(x) if isinstance(x, tuple) else x for x in v]
        else:
            out[f.name] = v
    return out


def flat_items(obj, prefix: str = ""):
    """``("model.polarity.mode", "shape")`` pairs for every parameter."""
    for f in fields(obj):
        v = getattr(obj, f.name)
        if is_dataclass(v):
            yield from flat_items(v, prefix + f.name + ".")
        else:
            yield prefix + f.name, v


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def to_toml(scene: Scene) -> str:
    """The resolved scene as TOML; ``loads(to_toml(s))`` gives back ``s``."""
    data = to_dict(scene)
    lines = [f"name = {_toml_value(data.pop('name'))}", f"seed = {data.pop('seed')}"]

    def table(name, d):
        lines.append(f"\n[{name}]")
        subs = []
        for k, v in d.items():
            if isinstance(v, dict):
                subs.append((k, v))
            else:
                lines.append(f"{k} = {_toml_value(v)}")
        for k, v in subs:
            table(f"{name}.{k}", v)

    for k, v in data.items():
        table(k, v)
    return "\n".join(lines) + "\n"


def default() -> Scene:
    return Scene()
