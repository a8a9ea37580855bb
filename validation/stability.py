"""Hard cases: the largest stable time step of each IMEX scheme, and a long run.

For every case and scheme, runs of a fixed duration are tried on a ladder of ``dt``
values, smallest first, until a guard (:mod:`spectralcells.guards`: NaN/Inf, range,
leak, area, grid-scale) fires; the largest ``dt`` that ran through is the stable one.
Every run of a case starts from the same fields. Cases:

``paper``     the paper's monolayer at packing fraction 1, passively relaxed first
``discs-R``   the same cells started from discs of radius ``R`` (heavy overlap), no
              relaxation (the C++ finite-difference code gives NaN here at dt = 0.1)
``active``    strong activity, ``zeta = 0.1``, ``alpha = 0.2``
``thin``      thin interfaces, ``lam = 1``
``movie``     800 cells on 200 x 200, the supplementary movies' size (not in --quick)
``long``      one long run at the shipped ``dt``, tracking area and free energy
``stabilisation``  a linear stabilisation constant ``S`` (``S phi`` added to the
              implicit operator and subtracted explicitly, applied here by wrapping the
              layer, not an option of the solver: it does not pay, see STABILITY.md)
``shipped``   the model parameters of every scene in ``runs/`` and of the corners of the
              sweeps in ``runs/sweeps/`` at their ``dt`` and scheme, then 1.5 and 2 times
              that ``dt``: is the default safely inside the stable range?

``--quick`` uses a quarter of the paper's box (58 cells on 54 x 54, same packing)
and a long run of 1000 time units. The full study uses the paper's box (233 cells on
108 x 108) for the first four cases, starting each ladder at the quick study's largest
stable ``dt``; ``movie`` relaxes for 50 time units and runs 20 at ``dt = 0.5`` and the
next rung (a step takes seconds there); the long run is 1e4 time units on the quarter
box. Results: ``validation/results/stability[_quick].csv`` (one row per
run), ``stability_long[_quick].csv`` and ``.png``; the tables are printed as markdown
for ``validation/STABILITY.md``.

    python validation/stability.py --quick          # about two minutes on two cores
    python validation/stability.py                  # the full study (long)
    python validation/stability.py --cases paper,thin --schemes sbdf2
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from _common import write_rows  # noqa: E402
from spectralcells import initial, physics  # noqa: E402
from spectralcells import scene as scene_mod  # noqa: E402
from spectralcells.guards import DivergenceGuard, SimulationDiverged  # noqa: E402
from spectralcells.simulation import Observer, Simulation, relax  # noqa: E402

RESULTS = HERE / "results"
CACHE = HERE.parent / "out" / "stability-cache"
SCHEMES = ("sbdf1", "sbdf2", "cnab2")
LADDER = (0.05, 0.1, 0.25, 0.4, 0.5, 0.6, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 4.0)
# numerics.coupling of every run (--coupling): the velocity coupling under study
COUPLING = "explicit"
MOVIE_RUNGS = {}   # scheme -> rungs of the 800-cell ladder (--movie-rungs)
# numerics.window of every run (--window; 0: the whole box). Start fields are always
# relaxed on the whole box, so both representations start from the same state.
WINDOW = 0.0


def base_scene(cells: int, box: float, **over):
    """The paper's parameters (alpha = 0.05, zeta = 0.02, shape polarity) for ``cells``
    cells in a ``box`` x ``box`` periodic domain."""
    o = {"seed": 1, "domain.size": [box, box], "cells.count": cells, "cells.relax": 0,
         "time.dt": 0.5, "time.duration": 100.0, "time.output_interval": 0.5,
         "numerics.planner": "estimate", "numerics.wisdom": False, "guards.every": 5,
         "numerics.coupling": COUPLING, "numerics.window": WINDOW}
    o.update(over)
    return scene_mod.loads("", o, name="stability")


SIZES = {"quick": (58, 54.0), "full": (233, 108.0), "movie": (800, 200.0)}
LONG_HEADER = ("time,area_mean,area_min,area_max,speed_mean,free_energy,max_step_over_lam,"
               "speed_max_over_median")


class Track(Observer):
    """Per-frame summaries: mean and extreme area ``A/(pi R^2)``, mean speed, ``F``."""

    def __init__(self, every, path=None):
        self.every = every
        self.rows = []
        self.path = path   # when set, the rows so far are rewritten after each sample


    def __call__(self, frame):
        R = frame.sim.scene.cells.radius
        a = frame.rates.area / (math.pi * R * R)
        speed = np.hypot(frame.rates.vcx, frame.rates.vcy)
        s = frame.sim.scene
        self.rows.append((frame.time, float(a.mean()), float(a.min()), float(a.max()),
                          float(speed.mean()), frame.free_energy(),
                          float(speed.max()) * s.time.dt / s.model.lam,
                          float(speed.max() / max(np.median(speed), 1e-300))))
        if self.path is not None:
            np.savetxt(self.path, np.array(self.rows), delimiter=",", header=LONG_HEADER,
                       comments="")


def start_fields(scene, kind: str, relax_time: float, log):
    """``(phi, theta)`` at time 0 of a case, cached: relaxed from the paper's R/2 discs
    with SBDF1 at dt = 0.5 (``kind = "relaxed"``), or discs of radius R (``"discs"``)."""
    n, (Lx, Ly), R = scene.cells.count, scene.domain.size, scene.cells.radius
    key = f"{kind}-{n}-{Lx:g}-lam{scene.model.lam:g}-relax{relax_time:g}.npz"
    path = CACHE / key
    if path.exists():
        with np.load(path) as z:
            return z["phi"], z["theta"]
    rng = np.random.default_rng(scene.seed)
    centres = initial.random_centres(n, (Lx, Ly), R, rng)
    theta = rng.uniform(-np.pi, np.pi, n)
    scene = scene.with_overrides({"numerics.window": 0.0})
    sim = Simulation(scene)
    g = sim.grid
    if kind == "discs":
        phi = initial.disc_fields(g, centres, R, scene.model.lam)
    else:
        phi = initial.disc_fields(g, centres, 0.5 * R, scene.model.lam)
        t0 = time.perf_counter()
        rs = scene.with_overrides({"time.dt": 0.5, "time.scheme": "sbdf1"})
        phi = relax(rs, phi, g, round(relax_time / 0.5),
                    [DivergenceGuard.from_scene(rs, phase="relaxation")])
        log(f"  relaxed {n} cells for {relax_time:g} ({time.perf_counter() - t0:.0f} s)")
    CACHE.mkdir(parents=True, exist_ok=True)
    np.savez(path, phi=phi, theta=theta)
    return phi, theta


def stabilise(sim, S):
    """Linear stabilisation: ``(L - S) u`` implicit, ``N + S u`` explicit (same equation)."""
    layer = sim.layer
    layer.lin_diag = layer.lin_diag + S
    explicit = layer.explicit

    def stabilised(phih, theta):
        r = explicit(phih, theta)
        r.Nh += S * phih
        return r

    layer.explicit = stabilised


def trial(scene, phi, theta, scheme, dt, duration, S=0.0):
    """One run; returns a result row (status ``ok`` or the failed check)."""
    s = scene.with_overrides({"time.scheme": scheme, "time.dt": dt, "time.duration": duration,
                              "time.output_interval": dt})
    sim = Simulation(s)
    if S:
        stabilise(sim, S)
    state = sim.state_from_fields(phi, theta, np.random.default_rng(s.seed + 1))
    steps = round(duration / dt)
    track = Track(every=max(1, round(duration / dt / 50)))
    guard = DivergenceGuard.from_scene(s)
    t0 = time.perf_counter()
    status, t_fail, message = "ok", "", ""
    try:
        state = sim.run(state, steps, [guard, track])
    except SimulationDiverged as exc:
        status, t_fail, message = exc.check, exc.time, str(exc)
    wall = time.perf_counter() - t0
    rows = np.array(track.rows) if track.rows else np.full((1, 7), np.nan)
    last = rows[-1]
    return {"scheme": scheme, "dt": dt, "duration": duration, "status": status,
            "t_fail": t_fail, "area_mean": last[1], "area_min": rows[:, 2].min(),
            "area_max": rows[:, 3].max(), "speed_mean": float(np.mean(rows[1:, 4]))
            if len(rows) > 1 else np.nan, "F_end": last[5], "F_start": rows[0, 5],
            "step_over_lam": rows[:, 6].max(),
            "ms_per_step": 1e3 * wall / max(1, state.step), "message": message}


def ladder(scene, phi, theta, scheme, duration, start, log, max_runs=99):
    """Runs up the ``dt`` ladder from ``start`` until the first failure; when ``start``
    itself fails, down the ladder until one passes. At most ``max_runs`` runs."""
    rows = []

    def one(dt):
        r = trial(scene, phi, theta, scheme, dt, duration)
        rows.append(r)
        log(f"    {scheme:6s} dt = {dt:<5g} {r['status']:10s} t_fail = {r['t_fail']!s:6s} "
            f"area {r['area_min']:.2f}..{r['area_max']:.2f} speed {r['speed_mean']:.4f} "
            f"max|V|dt/lam {r['step_over_lam']:.3f} ({r['ms_per_step']:.1f} ms/step)")
        return r["status"] == "ok"

    dts = [dt for dt in LADDER if scene_mod._multiple(duration, dt)]
    i0 = dts.index(start)
    if one(dts[i0]):
        for dt in dts[i0 + 1:]:
            if len(rows) >= max_runs or not one(dt):
                break
    else:
        for dt in reversed(dts[:i0]):
            if len(rows) >= max_runs or one(dt):
                break
    return rows


def quick_start(case, scheme):
    """The full study starts each ladder at the quick study's largest stable ``dt``
    (one rung below the first failure), to spend its time near the limit."""
    path = RESULTS / ("stability_implicit_quick.csv" if COUPLING == "implicit"
                      else "stability_quick.csv")
    if not path.exists():
        return None
    with open(path) as fh:
        ok = [float(r["dt"]) for r in csv.DictReader(fh)
              if r["case"] == case and r["scheme"] == scheme and r["status"] == "ok"]
    return max(ok) if ok else None


def run_case(name, quick, schemes, log):
    cells, box = SIZES["quick" if quick or name == "long" else "full"]
    duration = 60.0
    relax_time = 100.0 if quick else 200.0
    max_runs = 99
    over, kind, start = {}, "relaxed", 0.25 if quick else 0.4
    if name == "discs-R":
        kind = "discs"
    elif name == "active":
        over = {"model.zeta": 0.1, "model.alpha": 0.2}
        start = 0.25
    elif name == "thin":
        over = {"model.lam": 1.0}
    elif name == "movie":
        cells, box = SIZES["movie"]
        # 60 time units per rung from 50 of relaxation (3-4 s per step here: a full
        # ladder is out of reach): two rungs per scheme, from the quarter box's limit
        # on the paper's parameters (up one rung if it holds, down one if not)
        duration, relax_time, max_runs = 60.0, 50.0, 2
        start = 0.5 if COUPLING == "explicit" else 1.0
    if WINDOW:   # a new representation: every ladder from the same rung
        start = 0.5
    scene = base_scene(cells, box, **over)
    log(f"case {name}: {cells} cells on {box:g}x{box:g}, {duration:g} time units per run")
    phi, theta = start_fields(scene, kind, relax_time, log)
    rows = []
    for scheme in schemes:
        if name == "movie":
            first = start if WINDOW else (quick_start("paper", scheme) or start)
            max_runs = MOVIE_RUNGS.get(scheme, 2)
        else:
            first = start if quick or WINDOW else (quick_start(name, scheme) or start)
        for r in ladder(scene, phi, theta, scheme, duration, first, log, max_runs):
            rows.append({"case": name, "cells": cells, "box": box, **r})
    return rows


def long_run(quick, dt, log, scheme="sbdf1", size="quick", path=None):
    """A long run at the shipped ``dt``: area and free energy sampled every 10 time
    units (written to ``path`` as they come). Returns the samples (columns:
    ``LONG_HEADER``). ``size``: ``"quick"`` (58 cells) or ``"full"`` (the paper's 233,
    relaxed for 200 time units)."""
    cells, box = SIZES[size]
    duration = 1000.0 if quick else 10000.0
    scene = base_scene(cells, box)
    phi, theta = start_fields(scene, "relaxed", 100.0 if size == "quick" else 200.0, log)
    s = scene.with_overrides({"time.scheme": scheme, "time.dt": dt, "time.duration": duration,
                              "time.output_interval": dt})
    sim = Simulation(s)
    state = sim.state_from_fields(phi, theta, np.random.default_rng(s.seed + 1))
    track = Track(every=round(10.0 / dt), path=path)
    log(f"long run: {cells} cells on {box:g}x{box:g}, {scheme} dt = {dt:g}, {duration:g} time units")
    t0 = time.perf_counter()
    status = "ok"
    try:
        sim.run(state, round(duration / dt), [DivergenceGuard.from_scene(s), track])
    except SimulationDiverged as exc:
        status = str(exc)
    log(f"  {status} after {time.perf_counter() - t0:.0f} s")
    return np.array(track.rows), status


def sweep_corners():
    """``(label, model overrides, dt, scheme)`` of the most active corner of every sweep
    in ``runs/sweeps/`` (full and ``[reduced]``): each numeric ``model.*`` grid key at
    its largest value, ``model.polarity.mode`` at ``velocity`` when it is swept."""
    from spectralcells._toml import tomllib
    from spectralcells.sweep import resolved_set

    out = []
    for path in sorted((HERE.parent / "runs" / "sweeps").glob("*.toml")):
        data = tomllib.loads(path.read_text())
        for variant in ("full", "reduced"):
            fixed = resolved_set(path, data)
            grid = dict(data.get("grid", {}))
            if variant == "reduced":
                if "reduced" not in data:
                    continue
                fixed.update(data["reduced"].get("set", {}))
                grid.update(data["reduced"].get("grid", {}))
            over = {k: v for k, v in fixed.items() if k.startswith("model.")}
            # the sweep's own velocity coupling (the solver's default unless it pins one)
            over["numerics.coupling"] = fixed.get("numerics.coupling",
                                                  scene_mod.Numerics().coupling)
            for k, vals in grid.items():
                if not k.startswith("model.") or not vals:
                    continue
                if all(isinstance(v, (int, float)) for v in vals):
                    over[k] = max(vals)
                else:
                    over[k] = "velocity" if "velocity" in vals else vals[0]
            out.append((f"{path.stem} ({variant})", over, float(fixed.get("time.dt", 0.25)),
                        str(fixed.get("time.scheme", "sbdf1")).lower()))
    return out


def shipped_cases():
    """``(label, overrides, dt, scheme)`` of every ``runs/*.toml`` scene and sweep corner,
    moved to the quarter box (the same packing fraction)."""
    out = []
    for path in sorted((HERE.parent / "runs").glob("*.toml")):
        sc = scene_mod.load(path)
        over = {k: v for k, v in scene_mod.flat_items(sc) if k.startswith("model.")}
        over["numerics.coupling"] = sc.numerics.coupling
        if sc.numerics.window:   # runs/large.toml: on its windows
            over["numerics.window"] = sc.numerics.window
        out.append((path.stem, over, sc.time.dt, sc.time.scheme.lower()))
    return out + sweep_corners()


def run_shipped(log):
    cells, box = SIZES["quick"]
    rows = []
    log(f"case shipped: {cells} cells on {box:g}x{box:g}, 60 time units per run")
    for label, over, dt, scheme in shipped_cases():
        scene = base_scene(cells, box, **over)
        phi, theta = start_fields(scene, "relaxed", 100.0, log)
        for factor in (1.0, 1.5, 2.0):
            r = trial(scene, phi, theta, scheme, dt * factor, 60.0)
            rows.append({"case": "shipped", "scene": label, "factor": factor,
                         "coupling": over["numerics.coupling"], **r})
            log(f"    {label:36s} {scheme} dt = {dt * factor:<5g} ({factor:g} x) "
                f"{r['status']:8s} t_fail = {r['t_fail']!s:6s} speed {r['speed_mean']:.4f}  "
                + " ".join(f"{k[6:]}={v}" for k, v in over.items()
                           if k in ("model.alpha", "model.zeta", "model.omega")))
            if r["status"] != "ok":
                break
    return rows


def run_stabilisation(log):
    cells, box = SIZES["quick"]
    movie3 = scene_mod.load(HERE.parent / "runs" / "movie3.toml")
    m3 = {k: v for k, v in scene_mod.flat_items(movie3) if k.startswith("model.")}
    rows = []
    log(f"case stabilisation: {cells} cells on {box:g}x{box:g}, sbdf1, 60 time units per run")
    for label, over, dts in (("paper", {}, (0.5, 1.0)), ("movie3", m3, (0.25, 0.5))):
        scene = base_scene(cells, box, **over)
        phi, theta = start_fields(scene, "relaxed", 100.0, log)
        for dt in dts:
            for S in (0.0, 0.3, 1.0, 3.0):
                r = trial(scene, phi, theta, "sbdf1", dt, 60.0, S=S)
                rows.append({"case": "stabilisation", "scene": label, "S": S, **r})
                log(f"    {label:8s} dt = {dt:<5g} S = {S:<4g} {r['status']:8s} "
                    f"t_fail = {r['t_fail']!s:6s} speed {r['speed_mean']:.4f}")
    return rows


def shipped_table(rows):
    out = ["| scene | scheme, coupling | shipped dt | 1.5 x | 2 x |", "|---|---|---|---|---|"]
    for label in dict.fromkeys(r["scene"] for r in rows):
        rs = {r["factor"]: r for r in rows if r["scene"] == label}
        r1 = rs[1.0]
        cells = []
        for f in (1.0, 1.5, 2.0):
            r = rs.get(f)
            cells.append("-" if r is None else "ok" if r["status"] == "ok"
                         else f"{r['status']} (t = {r['t_fail']:g})")
        out.append(f"| {label} | {r1['scheme']}, {r1.get('coupling', '')} | {r1['dt']:g}: "
                   f"{cells[0]} | {cells[1]} | "
                   f"{cells[2]} |")
    return "\n".join(out)


def table(rows, schemes):
    """Markdown: per case and scheme the largest dt that ran through, and the first
    that failed with its check."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    out = ["| case | " + " | ".join(schemes) + " |", "|---|" + "---|" * len(schemes)]
    for c in cases:
        cells = []
        for s in schemes:
            rs = [r for r in rows if r["case"] == c and r["scheme"] == s]
            if not rs:
                cells.append("-")
                continue
            ok = [r["dt"] for r in rs if r["status"] == "ok"]
            bad = [r for r in rs if r["status"] != "ok"]
            txt = f"{max(ok):g}" if ok else "< " + f"{min(r['dt'] for r in rs):g}"
            if bad:
                txt += f" ({bad[0]['dt']:g}: {bad[0]['status']} at t = {bad[0]['t_fail']:g})"
            else:
                txt += " (largest tried)"
            cells.append(txt)
        out.append(f"| {c} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="quarter box, short runs")
    p.add_argument("--cases",
                   default="paper,discs-R,active,thin,movie,shipped,stabilisation,long")
    p.add_argument("--schemes", default=",".join(SCHEMES))
    p.add_argument("--coupling", choices=("explicit", "implicit"), default="explicit",
                   help="numerics.coupling of every run (results get an _implicit suffix)")
    p.add_argument("--long-dt", type=float, default=0.25, help="dt of the long run")
    p.add_argument("--tag", default="", help="appended to the result file names")
    p.add_argument("--movie-rungs", default="2",
                   help="dt rungs per scheme for the 800-cell case: one number, or one per "
                        "scheme (e.g. 2,1,1)")
    p.add_argument("--window", type=float, default=0.0,
                   help="numerics.window of every run (results get a _windowW suffix)")
    p.add_argument("--long-size", choices=("quick", "full"), default="quick",
                   help="long run on the quarter box (58 cells) or the paper's (233)")
    args = p.parse_args(argv)
    cases = args.cases.split(",")
    schemes = tuple(args.schemes.split(","))
    if args.quick and "movie" in cases:
        cases.remove("movie")
    global COUPLING, WINDOW
    COUPLING = args.coupling
    WINDOW = args.window
    suffix = ("_implicit" if COUPLING == "implicit" else "") + ("_quick" if args.quick else "") \
        + (f"_window{WINDOW:g}" if WINDOW else "") + args.tag
    global MOVIE_RUNGS
    rungs = [int(x) for x in args.movie_rungs.split(",")]
    MOVIE_RUNGS = dict(zip(schemes, rungs * len(schemes) if len(rungs) == 1 else rungs))
    RESULTS.mkdir(parents=True, exist_ok=True)

    def log(msg):
        print(msg, flush=True)

    rows = []
    for c in cases:
        if c not in ("long", "shipped", "stabilisation"):
            rows += run_case(c, args.quick, schemes, log)
            write_rows(RESULTS / f"stability{suffix}.csv", rows)   # after each case
    if "stabilisation" in cases:
        stab = run_stabilisation(log)
        path = RESULTS / f"stability_stabilisation{suffix}.csv"
        write_rows(path, stab)
        log(f"wrote {path}")
    if "shipped" in cases:
        ship = run_shipped(log)
        path = RESULTS / f"stability_shipped{suffix}.csv"
        write_rows(path, ship)
        log(f"wrote {path}\n")
        log(shipped_table(ship))
    if rows:
        log(f"wrote {RESULTS / f'stability{suffix}.csv'}\n")
        log(table(rows, schemes))
    if "long" in cases:
        if args.long_size == "full":
            suffix += "_paper"
        path = RESULTS / f"stability_long{suffix}.csv"
        samples, status = long_run(args.quick, args.long_dt, log, size=args.long_size,
                                   path=path)
        np.savetxt(path, samples, delimiter=",", header=LONG_HEADER, comments="")
        log(f"wrote {path}")
        _plot_long(samples, RESULTS / f"stability_long{suffix}.png", args.long_dt,
                   SIZES[args.long_size])
        a, F = samples[:, 1], samples[:, 5]
        half = len(a) // 2
        log(f"long run ({status}): mean area {a[0]:.4f} -> {a[-1]:.4f} (second-half mean "
            f"{a[half:].mean():.4f}, drift {a[half:].mean() - a[half // 2:half].mean():+.4f}), "
            f"F {F[0]:.3f} -> {F[-1]:.3f} (second-half mean {F[half:].mean():.3f} +- "
            f"{F[half:].std():.3f})")


def _plot_long(samples, path, dt, size=SIZES["quick"]):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return
    t = samples[:, 0]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    ax[0].plot(t, samples[:, 1], label="mean")
    ax[0].fill_between(t, samples[:, 2], samples[:, 3], alpha=0.3, label="min..max")
    ax[0].set_xlabel("t")
    ax[0].set_ylabel(r"$A_i / \pi R^2$")
    ax[0].legend()
    ax[1].plot(t, samples[:, 5])
    ax[1].set_xlabel("t")
    ax[1].set_ylabel("free energy F")
    fig.suptitle(f"long run, {size[0]} cells on {size[1]:g}x{size[1]:g}, sbdf1, dt = {dt:g}, "
                 f"{COUPLING} coupling")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
