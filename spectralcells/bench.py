"""``spectralcells bench``: speed of the time step, and what it is made of.

On the paper's monolayer (233 cells, 108 x 108, paper parameters, relaxed from the
paper's ``R/2`` discs) and on scenes that scale it (cells at fixed packing, grids at
fixed cells with refined ``h``), for 1 and 2 FFTW threads, it reports

- milliseconds per step (median over repetitions after warm-up) and simulated time
  units per wall second at the scene's ``dt``;
- the **FFT ratio**: the step's time over that of one batched forward plus one
  batched inverse transform of all cell fields with the same plans, timed in the
  same process, interleaved with the steps (so machine load hits both alike);
- the peak resident memory of a process that ran only that case;
- a breakdown by phase: spectra (Parseval integrals, transform inputs), transforms,
  real-space terms (pressure, local rate and forces, scalar fields), the integrator
  step, polarity, observers (a netCDF frame amortised over its output interval).

Each case runs in a fresh subprocess (clean peak memory, its own plans). Relaxed
states are cached under ``~/.cache/spectralcells`` (``$SPECTRALCELLS_CACHE``) and
rebuilt when missing; scaled grids interpolate the relaxed paper state spectrally.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyfftw

from .accuracy import ACCURATE_DT_STABILISED

PAPER_RELAX = 2000.0      # the paper's passive relaxation (time units)
SCALING_RELAX = 100.0     # cell-count scaling scenes: the step cost does not depend on it
COLUMNS = ["scene", "cells", "grid", "threads", "dtype", "scheme", "dt", "ms_per_step",
           "time_units_per_s", "fft_ratio", "ms_fft_pair", "peak_mb", "ns_per_cell_point",
           "kernels", "ms_spectra",
           "ms_transforms", "ms_real", "ms_step", "ms_polarity", "ms_observers", "reps",
           "coupling", "ms_coupling", "window", "stabiliser", "error", "error_measure"]
# per-cell windows (numerics.window) for the scaling at fixed packing (docs/performance.md)
WINDOW = 32.0
# the recommended step with the implicit velocity coupling (docs/performance.md)
IMPLICIT_DT = 1.0
# the local formulation's largest step below the FD reference's error, stabilised SBDF2
# with S = 0.5 (docs/numerics.md)
FASTEST_LOCAL_DT = ACCURATE_DT_STABILISED[("sbdf2", "local")][0.5]


# the committed studies that measured the error of a setting (a source checkout has them)
STUDIES = Path(__file__).resolve().parents[1] / "validation" / "results"


def _rows(name, studies=None):
    path = (STUDIES if studies is None else Path(studies)) / name
    if not path.is_file():
        return []
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def stabiliser_rows(studies=None):
    """validation/stabiliser.py's rows (in ``studies``, default :data:`STUDIES`):
    stabiliser.csv (float64, no dtype column) and stabiliser_float32.csv (settings
    measured in single precision), and the rungs that do not divide their 24 time units
    (``*_dt2.5.csv``, over 20) where those lack them. The bench's error column, the
    docs' stabiliser table and the accuracy guard's test all read them here."""
    rows = _rows("stabiliser.csv", studies) + _rows("stabiliser_float32.csv", studies)

    def key(r):
        return (r["velocity"], r["scheme"], float(r["stabiliser"]), float(r["dt"]),
                r.get("dtype", "float64"))

    have = {key(r) for r in rows}
    return rows + [r for r in _rows("stabiliser_dt2.5.csv", studies) + _rows(
        "stabiliser_float32_dt2.5.csv", studies) if key(r) not in have]


def known_error(scene) -> tuple[float, str]:
    """``(error, measure)``: the relative L2 error of ``phi`` that a committed study
    measured for the scene's setting on the paper's monolayer (233 cells, 108 x 108),
    and which study: ``throughput`` (validation/throughput.py: 20 time units against a
    converged run at h = 1/2, so the spatial error is in it), ``local_dt``
    (validation/local.py: 20 time units against SBDF2 at dt = 1/32 on the same geometry)
    or ``stabiliser`` (validation/stabiliser.py: the same over 24 time units, windows of
    32). ``(nan, "")`` where none did."""
    from .sweep import same_value as _same

    nan = (float("nan"), "")
    if scene.cells.count != 233 or tuple(scene.domain.size) != (108.0, 108.0):
        return nan
    t, nu = scene.time, scene.numerics
    want = {"scheme": t.scheme, "dt": t.dt}
    if scene.model.velocity == "local":
        if nu.stabiliser:
            found, measure = [r for r in stabiliser_rows()
                              if r["velocity"] == "local" and _same(r["stabiliser"],
                                                                     nu.stabiliser)
                              and r.get("dtype", "float64") == nu.dtype
                              and nu.window == 32.0], "stabiliser"
        elif nu.dtype == "float64":
            found, measure = [r for r in _rows("local_dt.csv") if _same(r["window"], nu.window)],\
                "local_dt"
        else:
            return nan
    elif nu.stabiliser:
        return nan
    else:
        name = "throughput_windows.csv" if nu.window else "throughput.csv"
        want.update(method="spectral", h=scene.domain.spacing, coupling=nu.coupling,
                    dtype=nu.dtype)
        if nu.window:
            want["window"] = nu.window
        found, measure = _rows(name), "throughput"
    found = [r for r in found if all(_same(r[k], v) for k, v in want.items())]
    return (float(found[0]["error"]), measure) if len(found) == 1 else nan


def cache_dir() -> Path:
    from .grid import wisdom_path
    return wisdom_path().parent


def bench_scene(cells=233, size=108.0, spacing=1.0, threads=1, dtype="float64",
                overrides=None):
    """The paper's scene with ``cells`` cells on a ``size``-square box."""
    from . import scene as scene_mod
    base = {"cells.count": cells, "domain.size": [size, size], "domain.spacing": spacing,
            "numerics.threads": threads, "numerics.dtype": dtype, "cells.relax": 0.0,
            "time.dt": 0.5, "output.fields": True}
    base.update(overrides or {})
    return scene_mod.loads("", base, name=f"bench-{cells}")


def relaxed_fields(cells, size, relax, seed=0, quiet=False):
    """``(phi, theta)`` of ``cells`` cells on a ``size``-square box (h = 1) after
    ``relax`` time units of passive relaxation at ``dt = 0.5`` from the paper's
    ``R/2`` discs; cached on disk."""
    path = cache_dir() / f"bench-{cells}cells-{size:g}L-relax{relax:g}-seed{seed}.npz"
    if path.is_file():
        with np.load(path) as f:
            return f["phi"], f["theta"]
    from .simulation import initial_state
    if not quiet:
        print(f"relaxing {cells} cells on {size:g}x{size:g} for {relax:g} time units "
              f"(once; cached in {path})", file=sys.stderr, flush=True)
    scene = bench_scene(cells, size, overrides={"cells.relax": relax, "seed": seed})
    sim, state = initial_state(scene)
    phi = sim.grid.irfft2(state.phih)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
    np.savez(tmp, phi=phi, theta=state.theta)
    os.replace(tmp, path)
    return phi, state.theta


def relaxed_windows(cells, size, relax, window, seed=0, quiet=False):
    """``(phi, origin, theta)``: :func:`relaxed_fields` relaxed and kept on per-cell
    windows of side ``window`` (no field ever on the whole box, so that scenes of
    thousands of cells fit in memory); cached on disk."""
    path = cache_dir() / (f"bench-{cells}cells-{size:g}L-relax{relax:g}-seed{seed}"
                          f"-window{window:g}.npz")
    if path.is_file():
        with np.load(path) as f:
            return f["phi"], f["origin"], f["theta"]
    from .simulation import initial_state
    if not quiet:
        print(f"relaxing {cells} cells on {size:g}x{size:g} in windows of {window:g} for "
              f"{relax:g} time units (once; cached in {path})", file=sys.stderr, flush=True)
    scene = bench_scene(cells, size, overrides={"cells.relax": relax, "seed": seed,
                                                "numerics.window": window})
    sim, state = initial_state(scene)
    phi = sim.cell_grid.irfft2(state.phih)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
    np.savez(tmp, phi=phi, origin=state.origin, theta=state.theta)
    os.replace(tmp, path)
    return phi, state.origin, state.theta


def resample(phi, shape):
    """Spectral interpolation (zero padding or truncation) of ``(cell, ny, nx)`` fields
    onto ``shape``; the fields are the same functions of the physical coordinates."""
    ny, nx = phi.shape[-2:]
    my, mx = shape
    fh = np.fft.fft2(phi)
    out = np.zeros(phi.shape[:-2] + (my, mx), complex)
    ky, kx = min(ny, my) // 2, min(nx, mx) // 2   # keep |k| below both Nyquists
    out[..., :ky, :kx] = fh[..., :ky, :kx]
    out[..., :ky, -kx + 1:] = fh[..., :ky, -kx + 1:]
    out[..., -ky + 1:, :kx] = fh[..., -ky + 1:, :kx]
    out[..., -ky + 1:, -kx + 1:] = fh[..., -ky + 1:, -kx + 1:]
    return np.fft.ifft2(out).real * (my * mx) / (ny * nx)


# ---------------------------------------------------------------------------------------
# one case, in this process

def _source_fields(case):
    """Initial fields of a case: a relaxed state on its own box (h = 1), resampled onto
    the case's grid when ``h != 1``."""
    phi, theta = relaxed_fields(case["cells"], case["size"], case["relax"])
    shape = (round(case["size"] / case["spacing"]),) * 2
    if phi.shape[-2:] != shape:
        phi = resample(phi, shape)
    return phi, theta


def timed_steps(sim, state, reps: int, warmup: int = 3):
    """Advance ``warmup + reps`` steps, timing each of the last ``reps`` and, just
    before each, one batched forward plus one batched inverse transform of all cells
    with the solver's own plans. Returns ``(state, steps, pairs, phases)`` (seconds;
    ``phases``: per step, the layer's phase timings plus ``integrator`` and ``total``).
    The state evolves exactly as in :meth:`Simulation.run` (tested)."""
    layer = sim.layer
    if layer.fused:
        buf = layer._buffers()
        fwd, inv = buf["fwd"], buf["inv_phi"]
    else:   # the shared plans run on their callers' arrays: give them their own
        fwd, inv = sim.grid.plans(sim.n)
        fwd.update_arrays(pyfftw.empty_aligned(fwd.input_array.shape, fwd.input_array.dtype),
                          fwd.output_array)
        inv.update_arrays(pyfftw.empty_aligned(inv.input_array.shape, inv.input_array.dtype),
                          pyfftw.empty_aligned(inv.output_array.shape, inv.output_array.dtype))
    if layer.fused and "inv_lap" in buf:   # dead between steps: no extra memory
        scratch = buf["inv_lap"].input_array
    else:
        scratch = pyfftw.empty_aligned(fwd.output_array.shape, fwd.output_array.dtype)
    pair, steps, phases = [], [], []
    try:
        for r in range(warmup + reps):
            timings = {}
            sim.time_phases(timings)
            # The fused forward plan writes into the last Nh (kept by multistep
            # schemes): point it at scratch before running it alone. The inverse
            # overwrites the last phi, which the step no longer needs.
            fwd.update_arrays(fwd.input_array, scratch)
            t0 = time.perf_counter()
            fwd.execute()
            inv.execute()
            t1 = time.perf_counter()
            rates = sim.evaluate(state)
            state = sim.advance(state, rates)
            t2 = time.perf_counter()
            if r >= warmup:
                steps.append(t2 - t1)
                pair.append(t1 - t0)
                phases.append(dict(timings, total=t2 - t1))
    finally:
        sim.time_phases(None)
    return state, steps, pair, phases


def peak_mb() -> float:
    """Peak resident memory of this process in MB: ``VmHWM`` (reset by ``exec``;
    ``ru_maxrss`` is not on Linux and would report the parent's peak)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_case(case) -> dict:
    """Time one case (a dict: scene, cells, size, spacing, threads, dtype, scheme, dt,
    relax, reps, overrides) in this process; returns a CSV row."""
    import tempfile

    from .observers import NetCDFWriter
    from .simulation import Frame, Simulation

    overrides = dict(case.get("overrides", {}))
    overrides.update({"time.scheme": case["scheme"], "time.dt": case["dt"]})
    window = float(case.get("window", 0.0))
    if window:
        overrides["numerics.window"] = window
    scene = bench_scene(case["cells"], case["size"], case["spacing"], case["threads"],
                        case["dtype"], overrides)
    if case.get("kernels"):
        os.environ["SPECTRALCELLS_KERNELS"] = case["kernels"]
    sim = Simulation(scene)
    if window:
        from .simulation import fields_to_state
        phi, origin, theta = relaxed_windows(case["cells"], case["size"], case["relax"], window)
        if phi.shape[-2:] != sim.cell_grid.shape:   # refined h: the same windows, finer
            phi = resample(phi, sim.cell_grid.shape)
            origin = origin * round(1.0 / case["spacing"])
        state = fields_to_state(sim.cell_grid, phi, theta, np.random.default_rng(1))
        state.origin = origin.copy()
    else:
        phi, theta = _source_fields(case)
        state = sim.state_from_fields(phi, theta, np.random.default_rng(1))
    del phi
    layer, grid = sim.layer, sim.grid
    cell_grid = sim.cell_grid
    reps = int(case["reps"])
    state, steps, pair, phases = timed_steps(sim, state, reps)
    if not np.all(np.isfinite(state.phih)):
        raise RuntimeError(f"case {case['scene']} diverged while being timed")
    ms = 1e3 * float(np.median(steps))
    ms_pair = 1e3 * float(np.median(pair))

    # Observers: one netCDF frame (fields, series, free energy) per output interval.
    with tempfile.TemporaryDirectory() as tmp:
        writer = NetCDFWriter(Path(tmp) / "bench.nc", scene, every=scene.output_every)
        writer.start(sim, state, 10 * scene.output_every)
        rates = sim.evaluate(state)
        writes = []
        s0 = state.step
        for k in range(3):
            state.step = s0 + k * scene.output_every
            t0 = time.perf_counter()
            writer(Frame(state, rates, sim))
            writes.append(time.perf_counter() - t0)
        writer.finish(sim, state)
    ms_obs = 1e3 * float(np.median(writes)) / scene.output_every

    # medians per phase (means would be dominated by the odd slow repetition)
    t = {k: 1e3 * float(np.median([p.get(k, 0.0) for p in phases])) for k in phases[0]}
    ms_step = t.pop("integrator")
    t.pop("total")
    fused = bool(t)
    ms_real = t.get("pressure", 0.0) + t.get("local", 0.0) + t.get("scalar", 0.0) \
        + t.get("fourier", 0.0)
    # what is left of each repetition: polarity and the loop's bookkeeping
    polarity = float(np.median([p["total"] - p["integrator"] - sum(
        v for k, v in p.items() if k not in ("total", "integrator")) for p in phases])) * 1e3
    row = {
        "scene": case["scene"], "cells": case["cells"],
        "grid": f"{grid.nx}x{grid.ny}", "threads": case["threads"], "dtype": case["dtype"],
        "scheme": case["scheme"], "dt": case["dt"], "ms_per_step": ms,
        "time_units_per_s": case["dt"] / (ms * 1e-3), "fft_ratio": ms / ms_pair,
        "ms_fft_pair": ms_pair,
        "peak_mb": peak_mb(),
        # per point of the cells' own grids (the box, or the windows)
        "ns_per_cell_point": 1e6 * ms / (sim.n * cell_grid.nx * cell_grid.ny),
        "kernels": "fused" if layer.fused else "numpy",
        "ms_spectra": t.get("spectra", float("nan")),
        "ms_transforms": t.get("transforms", 0.0) + t.get("forward", 0.0) if fused else float("nan"),
        "ms_real": ms_real if fused else float("nan"), "ms_step": ms_step,
        "ms_polarity": max(polarity, 0.0) if fused else float("nan"), "ms_observers": ms_obs,
        "reps": reps, "coupling": scene.numerics.coupling,
        "ms_coupling": t.get("coupling", 0.0) if fused else float("nan"),
        "window": f"{cell_grid.nx}x{cell_grid.ny}" if window else "box",
        "stabiliser": scene.numerics.stabiliser,
    }
    row["error"], row["error_measure"] = known_error(scene)
    return row


# ---------------------------------------------------------------------------------------
# what limits the step: stability and error of the active phase

def _active_sim(dt, scheme="sbdf1", advection="translate", overrides=None):
    from .simulation import Simulation
    o = {"model.zeta": 0.03, "model.alpha": 0.05, "numerics.advection": advection,
         "time.scheme": scheme, "time.dt": dt}
    o.update(overrides or {})
    scene = bench_scene(overrides=o)
    return Simulation(scene)


def holds(dt, advection, duration=100.0, scheme="sbdf1"):
    """Run the active phase (``zeta = 0.03``, ``alpha = 0.05``) of the relaxed paper
    monolayer for ``duration``; returns the time it diverged at (``phi`` not finite or
    outside ``[-0.5, 1.5]``, checked every step) or ``None`` if it held."""
    phi, theta = relaxed_fields(233, 108.0, PAPER_RELAX)
    sim = _active_sim(dt, scheme, advection)
    state = sim.state_from_fields(phi, theta, np.random.default_rng(0))
    for _ in range(round(duration / dt)):
        rates = sim.evaluate(state)
        f = rates.phi
        if not (np.isfinite(f).all() and f.min() > -0.5 and f.max() < 1.5):
            return state.time
        state = sim.advance(state, rates)
    return None


def step_error(dt, scheme, window=20.0, ref_dt=None, ref_scheme="sbdf2", advection="translate"):
    """``(relative L2, max |phi - phi_ref|, max centre-of-mass distance)`` after
    ``window`` time units of the active phase (noise off, so the runs are comparable),
    against ``ref_scheme`` at ``ref_dt`` (default ``dt/8``). The relative L2 error over
    all cells is the validation study's measure."""
    from .physics import centre_of_mass, minimum_image
    phi0, theta = relaxed_fields(233, 108.0, PAPER_RELAX)
    out = []
    for d, sch in ((dt, scheme), (ref_dt or dt / 8, ref_scheme)):
        sim = _active_sim(d, sch, advection, {"model.polarity.D_pol": 0.0})
        st = sim.state_from_fields(phi0, theta, np.random.default_rng(0))
        st = sim.run(st, round(window / d))
        out.append((sim.grid.irfft2(st.phih), centre_of_mass(st.phih, sim.grid)))
    (phi, (cx, cy)), (ref, (rx, ry)) = out
    dist = np.hypot(minimum_image(cx - rx, 108.0), minimum_image(cy - ry, 108.0))
    rel = np.sqrt(np.sum((phi - ref) ** 2) / np.sum(ref ** 2))
    return float(rel), float(np.abs(phi - ref).max()), float(dist.max())


def _dt_limits(args) -> int:
    print("# active phase of the relaxed paper monolayer, SBDF1, cell formulation, "
          "100 time units", flush=True)
    for advection, dts in (("explicit", (0.25, 0.5)), ("translate", (0.5, 1.0, 2.0))):
        for dt in dts:
            t0 = time.perf_counter()
            t = holds(dt, advection)
            res = "held" if t is None else f"diverged at t = {t:g}"
            print(f"advection = {advection:9s} dt = {dt:<5g} {res} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
    print("# error after 20 time units against SBDF2 at dt/8 (noise off): relative L2 "
          "of phi, max |phi - phi_ref|, max centre-of-mass distance", flush=True)
    for scheme, dt in (("sbdf1", 0.25), ("sbdf1", 0.5), ("sbdf1", 1.0), ("sbdf2", 0.5),
                       ("sbdf2", 1.0)):
        rel, e_phi, e_com = step_error(dt, scheme)
        print(f"{scheme} dt = {dt:<5g} L2 {rel:.3g}  max {e_phi:.3g}  com {e_com:.3g}",
              flush=True)
    return 0


# ---------------------------------------------------------------------------------------
# the suite

def paper_case(**kw):
    case = dict(scene="paper", cells=233, size=108.0, spacing=1.0, threads=1,
                dtype="float64", scheme="sbdf1", dt=0.5, relax=PAPER_RELAX, reps=10)
    case.update(kw)
    return case


def suite(quick: bool, threads=(1, 2), relax_paper=PAPER_RELAX):
    cases = []
    for th in threads:
        cases.append(paper_case(threads=th, relax=relax_paper))
    cases.append(paper_case(dtype="float32", relax=relax_paper))
    # the implicit velocity coupling at its recommended step (what meets the throughput
    # target: validation/throughput.py has the errors)
    for dtype in ("float64", "float32"):
        cases.append(paper_case(scene="paper-dt1", dtype=dtype, dt=IMPLICIT_DT,
                                relax=relax_paper, overrides={"numerics.coupling": "implicit"}))
    cases.append(paper_case(scene="paper-numpy", kernels="numpy", reps=3, relax=relax_paper))
    cases.append(paper_case(scene="paper-sbdf2", scheme="sbdf2", relax=relax_paper))
    # terms with zero coefficients must cost nothing: passive layer, one cell
    cases.append(paper_case(scene="paper-passive", relax=relax_paper,
                            overrides={"model.zeta": 0.0, "model.alpha": 0.0}))
    cases.append(paper_case(scene="one-cell", cells=1, size=108.0, relax=0.0, reps=20,
                            overrides={"model.zeta": 0.0, "model.alpha": 0.0}))
    cases.append(paper_case(scene="one-cell-active", cells=1, size=108.0, relax=0.0, reps=20))
    # per-cell windows: the paper's scene at the recommended step
    for dtype in ("float64", "float32"):
        cases.append(paper_case(scene="paper-window", dtype=dtype, dt=IMPLICIT_DT,
                                relax=SCALING_RELAX, window=WINDOW, reps=20))
    for th in threads[1:]:
        cases.append(paper_case(scene="paper-window", threads=th, dt=IMPLICIT_DT,
                                relax=SCALING_RELAX, window=WINDOW, reps=20))
    # the pointwise formulation (model.velocity = "local") at the settings of its cell
    # counterparts above (the ratio of the steps), and at its recommended step (SBDF2)
    local = {"model.velocity": "local"}
    cases.append(paper_case(scene="paper-local", relax=relax_paper, overrides=local))
    cases.append(paper_case(scene="paper-local-window", dt=IMPLICIT_DT, relax=SCALING_RELAX,
                            window=WINDOW, reps=20, overrides=local))
    cases.append(paper_case(scene="paper-local-window", dt=IMPLICIT_DT, scheme="sbdf2",
                            relax=SCALING_RELAX, window=WINDOW, reps=20, overrides=local))
    # its fastest setting below the FD reference's error: the stabilised SBDF2 at
    # dt = 2.5, in float64 and in float32 (the same error to four digits:
    # stabiliser_float32_dt2.5.csv), the latter at every thread count (the whole
    # protocol's setting)
    stab = {**local, "numerics.stabiliser": 0.5}
    cases.append(paper_case(scene="paper-local-window", dt=FASTEST_LOCAL_DT, scheme="sbdf2",
                            relax=SCALING_RELAX, window=WINDOW, reps=20, overrides=stab))
    for th in threads:
        cases.append(paper_case(scene="paper-local-window", dt=FASTEST_LOCAL_DT, scheme="sbdf2",
                                dtype="float32", threads=th, relax=SCALING_RELAX,
                                window=WINDOW, reps=20, overrides=stab))
    if quick:
        return cases
    for th in threads:
        # cells at the paper's packing on windows: linear in the cell count
        for cells, size, reps in ((58, 54.0, 40), (233, 108.0, 20), (932, 216.0, 10),
                                  (3728, 432.0, 5)):
            cases.append(paper_case(scene="cells-window", cells=cells, size=size,
                                    threads=th, dt=IMPLICIT_DT, relax=SCALING_RELAX,
                                    window=WINDOW, reps=reps))
        # a layer of 10^4 cells (1.5 GB; no phi output: a box frame would be 5e9 values)
        cases.append(paper_case(scene="cells-window", cells=10000, size=710.0, threads=th,
                                dt=IMPLICIT_DT, relax=SCALING_RELAX, window=WINDOW, reps=5,
                                overrides={"output.fields": False}))
        # grids at fixed cells on windows: O(L^2 log L) in the window's points
        for h, reps in ((0.5, 10), (0.25, 4)):
            cases.append(paper_case(scene="grid-window", spacing=h, threads=th,
                                    dt=IMPLICIT_DT, relax=SCALING_RELAX, window=WINDOW,
                                    reps=reps))
    for th in threads:
        # cells at the paper's packing (233 cells per 108^2)
        for cells, size, reps in ((58, 54.0, 30), (932, 216.0, 8)):
            cases.append(paper_case(scene="cells", cells=cells, size=size, threads=th,
                                    relax=SCALING_RELAX, reps=reps))
        # cells on the paper's grid: the step is linear in the cell count at a fixed
        # grid (fewer cells than confluence: the cost does not depend on the packing)
        if th == threads[0]:
            for cells, reps in ((58, 20), (116, 15)):
                cases.append(paper_case(scene="cells-fixed-grid", cells=cells, threads=th,
                                        relax=SCALING_RELAX, reps=reps))
        # grids at fixed cells, refined h (the paper's relaxed state, resampled)
        for h, reps in ((2.0, 30), (0.5, 8), (0.25, 4)):
            cases.append(paper_case(scene="grid", spacing=h, threads=th, reps=reps,
                                    relax=relax_paper))
    return cases


def run_case_subprocess(case) -> dict:
    cmd = [sys.executable, "-m", "spectralcells", "bench", "--case", json.dumps(case)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"bench case {case['scene']} failed:\n{res.stderr.strip()}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def format_table(rows) -> str:
    cols = [("scene", "{}"), ("cells", "{}"), ("grid", "{}"), ("threads", "{}"),
            ("dtype", "{}"), ("kernels", "{}"), ("scheme", "{}"), ("dt", "{:g}"),
            ("ms_per_step", "{:.1f}"), ("ns_per_cell_point", "{:.1f}"),
            ("time_units_per_s", "{:.1f}"), ("fft_ratio", "{:.2f}"), ("peak_mb", "{:.0f}"),
            ("ms_spectra", "{:.1f}"), ("ms_transforms", "{:.1f}"), ("ms_real", "{:.1f}"),
            ("ms_step", "{:.1f}"), ("ms_polarity", "{:.2f}"), ("ms_observers", "{:.2f}"),
            ("coupling", "{}"), ("ms_coupling", "{:.1f}"), ("window", "{}"),
            ("error", "{:.2e}")]
    head = [c for c, _ in cols]
    body = [[f.format(r[c]) for c, f in cols] for r in rows]
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(head, widths))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(b, widths)) for b in body]
    return "\n".join(lines)


def write_csv(rows, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})


def machine() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")),
                         "unknown CPU")
    except OSError:
        model = "unknown CPU"
    import pyfftw
    try:
        import numba
        nb = numba.__version__
    except ImportError:
        nb = "absent"
    load = ", load average %.1f at start" % os.getloadavg()[0] if hasattr(os, "getloadavg") else ""
    return (f"{model}, {os.cpu_count()} CPUs{load}; numpy {np.__version__}, "
            f"pyFFTW {pyfftw.__version__}, numba {nb}")


def _check_options(args) -> None:
    """Refuse bad options before minutes of measuring (exit 2, one line)."""
    from .datasets import writable_file
    from .scene import SceneError

    bad = [t for t in args.threads if t < 1]
    if bad:
        raise SceneError(f"--threads must be at least 1, got {bad[0]}")
    if args.csv:
        writable_file(args.csv, "--csv")


def _cmd(args) -> int:
    if args.case:
        print(json.dumps(measure_case(json.loads(args.case))))
        return 0
    _check_options(args)
    if args.dt_limits:
        return _dt_limits(args)
    relax_paper = PAPER_RELAX
    if args.quick and not (cache_dir() / f"bench-233cells-108L-relax{PAPER_RELAX:g}-seed0.npz").is_file():
        # A minute is not enough to relax 233 cells for 2000 time units; the step's cost
        # does not depend on how confluent the layer is.
        relax_paper = SCALING_RELAX
    cases = suite(args.quick, threads=tuple(args.threads), relax_paper=relax_paper)
    # build missing caches in this process before the timed subprocesses start
    for case in cases:
        if case.get("window"):
            relaxed_windows(case["cells"], case["size"], case["relax"], case["window"])
        elif case["relax"] > 0:
            relaxed_fields(case["cells"], case["size"], case["relax"])
    print(f"# {machine()}", flush=True)
    rows = []
    t0 = time.perf_counter()
    for case in cases:
        rows.append(run_case_subprocess(case))
        r = rows[-1]
        print(f"  {r['scene']:>15} {r['cells']:>4} cells {r['grid']:>8} {r['threads']} thr "
              f"{r['dtype']}: {r['ms_per_step']:.1f} ms/step, ratio {r['fft_ratio']:.2f}",
              file=sys.stderr, flush=True)
    print(format_table(rows))
    print(f"# {len(rows)} cases in {time.perf_counter() - t0:.0f} s")
    if args.csv:
        write_csv(rows, args.csv)
        print(f"wrote {args.csv}")
    return 0


def add_parser(sub):
    p = sub.add_parser("bench", help="benchmark the time step",
                       description="Time the step on the paper's monolayer and scaled scenes.")
    p.add_argument("--quick", action="store_true",
                   help="the paper's monolayer only (about a minute)")
    p.add_argument("--csv", metavar="PATH", help="write the results as CSV")
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2],
                   help="FFTW thread counts (default: 1 2)")
    p.add_argument("--dt-limits", action="store_true",
                   help="largest stable dt of the active phase (explicit vs translate "
                        "advection) and the error of larger steps (several minutes)")
    p.add_argument("--case", help=argparse.SUPPRESS)   # internal: one case, JSON in and out
    p.set_defaults(func=_cmd)
