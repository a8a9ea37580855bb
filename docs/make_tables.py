"""Regenerate the tables in ``docs/*.md`` from the committed CSVs in ``validation/results``.

Each table sits between two marker comments in a Markdown file::

    <!-- table:bench -->
    | ... generated ... |
    <!-- /table -->

and everything between the markers is replaced by the table of that name. Tables are
never edited by hand: change the CSV (rerun the study that writes it) or the table's
definition below, then run ``make docs``. ``--check`` rewrites nothing and exits 1 when a
file would change (the test suite runs it, so a stale table fails CI).

Only the standard library is used (``csv``), so the script runs without the package.
"""
from __future__ import annotations

import argparse
import csv
import math
import re
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"(<!-- table:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /table -->)",
                    re.DOTALL)


# ---------------------------------------------------------------------------------------
# reading and formatting

def read_csv(results: Path, name: str) -> list[dict]:
    with open(results / name, newline="") as fh:
        return list(csv.DictReader(fh))


def num(x) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def sig(x, digits=3) -> str:
    """``x`` to ``digits`` significant figures, without exponent for ordinary sizes
    (61.27 -> 61.3, 390.8 -> 391, 0.1484 -> 0.148); blank for NaN."""
    x = num(x)
    if math.isnan(x):
        return ""
    if math.isinf(x):
        return "inf"
    if x == 0:
        return "0"
    e = math.floor(math.log10(abs(x)))
    decimals = max(digits - 1 - e, 0)
    return f"{round(x, decimals):.{decimals}f}"


def fixed(x, decimals=1) -> str:
    x = num(x)
    return "" if math.isnan(x) else f"{x:.{decimals}f}"


def sci(x, digits=3) -> str:
    """``2.24e-2`` style, as the validation reports write errors."""
    x = num(x)
    if math.isnan(x):
        return ""
    if math.isinf(x):
        return "inf"
    if x == 0:
        return "0"
    m, e = f"{x:.{digits - 1}e}".split("e")
    return f"{m}e{int(e)}"


def dt_str(x) -> str:
    return f"{num(x):g}"


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def pick(rows: list[dict], **where) -> dict:
    """The one row whose columns equal ``where`` (numbers compared as numbers)."""
    def match(r):
        for k, v in where.items():
            if isinstance(v, (list, tuple)):
                if r[k] not in v:
                    return False
            elif isinstance(v, (int, float)):
                if num(r[k]) != v:
                    return False
            elif r[k] != v:
                return False
        return True
    found = [r for r in rows if match(r)]
    if len(found) != 1:
        raise LookupError(f"{len(found)} rows match {where}")
    return found[0]


def grid_label(r: dict, h) -> str:
    n = r["grid"].split("x")[0]
    return f"{n}^2 ({h:g})"


# ---------------------------------------------------------------------------------------
# performance (bench.csv and its sibling runs)

# The whole-box tables are the full run bench_run2.csv; bench_run1/3.csv are the two
# runs beside it that give the ranges in the throughput table.
WHOLE_BOX_RUN = "bench_run2.csv"
THREE_RUNS = ("bench_run1.csv", "bench_run2.csv", "bench_run3.csv")
PAPER_DT1 = ("paper-dt1", "paper-implicit")   # the scene's name in older CSVs


def t_bench(results):
    rows = read_csv(results, WHOLE_BOX_RUN)
    spec = [("paper", dict(scene="paper", threads=1, dtype="float64")),
            ("paper", dict(scene="paper", threads=2, dtype="float64")),
            ("paper", dict(scene="paper", threads=1, dtype="float32")),
            ("paper", dict(scene=PAPER_DT1, threads=1, dtype="float64")),
            ("paper", dict(scene=PAPER_DT1, threads=1, dtype="float32")),
            ("paper, NumPy reference", dict(scene="paper-numpy")),
            ("paper, SBDF2", dict(scene="paper-sbdf2")),
            ("paper, `zeta = alpha = 0`", dict(scene="paper-passive")),
            ("one cell, `zeta = alpha = 0`", dict(scene="one-cell")),
            ("one cell, active", dict(scene="one-cell-active"))]
    out = []
    for label, where in spec:
        r = pick(rows, **where)
        one_cell = r["cells"] == "1"
        out.append([label, r["cells"], r["grid"].split("x")[0] + "^2",
                    r["threads"], r["dtype"], dt_str(r["dt"]), sig(r["ms_per_step"]),
                    "" if one_cell else sig(r["time_units_per_s"]), fixed(r["fft_ratio"], 2),
                    sig(r["peak_mb"]), fixed(r["ms_spectra"]), fixed(r["ms_transforms"]),
                    fixed(r["ms_real"]), fixed(r["ms_coupling"]), fixed(r["ms_step"]),
                    fixed(r["ms_observers"])])
    return table(["scene", "cells", "grid", "thr", "dtype", "dt", "ms/step", "units/s",
                  "FFT ratio", "peak MB", "spectra", "transforms", "real space", "coupling",
                  "integrator", "observers"], out)


def t_scaling(results):
    rows = read_csv(results, WHOLE_BOX_RUN)
    spec = [(dict(scene="cells", cells=58), 1), (dict(scene="paper", dtype="float64"), 1),
            (dict(scene="cells", cells=932), 1), (dict(scene="cells-fixed-grid", cells=58), 1),
            (dict(scene="cells-fixed-grid", cells=116), 1),
            (dict(scene="grid", grid="54x54"), 2), (dict(scene="grid", grid="216x216"), 0.5),
            (dict(scene="grid", grid="432x432"), 0.25)]
    out = []
    for where, h in spec:
        r1 = pick(rows, threads=1, **where)
        try:
            r2 = sig(pick(rows, threads=2, **where)["ms_per_step"])
        except LookupError:
            r2 = ""
        out.append([f"{r1['cells']}, {grid_label(r1, h)}", sig(r1["ms_per_step"]),
                    fixed(r1["ns_per_cell_point"]), fixed(r1["fft_ratio"], 2),
                    sig(r1["peak_mb"]), r2])
    return table(["cells, grid (h)", "1 thread ms/step", "ns/(cell point)", "FFT ratio",
                  "peak MB", "2 threads ms/step"], out)


def t_bench_runs(results):
    """The paper's step (one thread, float64, dt 0.5) in every committed run."""
    out = []
    for name in ("bench_run1.csv", "bench_run2.csv", "bench_run3.csv", "bench.csv",
                 "bench_quick_run1.csv", "bench_quick_run2.csv", "bench_quick_run3.csv",
                 "bench_zorder_run1.csv", "bench_zorder_run2.csv", "bench_quick_run4.csv",
                 "bench_quick_run5.csv"):
        if not (results / name).exists():
            continue
        rows = read_csv(results, name)
        r = pick(rows, scene="paper", threads=1, dtype="float64")
        f32 = pick(rows, scene=PAPER_DT1, threads=1, dtype="float32")
        try:
            w = sig(pick(rows, scene="paper-window", dtype="float64", threads=1)["ms_per_step"])
        except LookupError:
            w = ""
        out.append([f"`{name}`", sig(r["ms_per_step"]), sig(r["ms_fft_pair"]),
                    fixed(r["fft_ratio"], 2), fixed(f32["time_units_per_s"]), w])
    return table(["run", "ms/step", "FFT pair ms", "FFT ratio",
                  "units/s (float32, dt 1)", "windows of 32 ms/step (dt 1)"], out)


def t_windows_bench(results):
    rows = read_csv(results, "bench.csv")
    spec = [(dict(scene="cells-window", cells=58), dict(scene="cells", cells=58), 1),
            (dict(scene="cells-window", cells=233), dict(scene="paper", dtype="float64"), 1),
            (dict(scene="cells-window", cells=932), dict(scene="cells", cells=932), 1),
            (dict(scene="cells-window", cells=3728), None, 1),
            (dict(scene="grid-window", grid="216x216"), dict(scene="grid", grid="216x216"), 0.5),
            (dict(scene="grid-window", grid="432x432"), dict(scene="grid", grid="432x432"),
             0.25)]
    out = []
    for where, box, h in spec:
        r1 = pick(rows, threads=1, **where)
        r2 = pick(rows, threads=2, **where)
        wb = ("(about 100 GiB: not run)" if box is None
              else sig(pick(rows, threads=1, **box)["ms_per_step"]))
        out.append([f"{r1['cells']}, {grid_label(r1, h)}",
                    r1["window"].split("x")[0] + "^2", sig(r1["ms_per_step"]),
                    fixed(1000 * num(r1["ms_per_step"]) / num(r1["cells"]), 0),
                    sig(r1["ms_fft_pair"], 2), fixed(r1["fft_ratio"], 1), sig(r1["peak_mb"]),
                    sig(r1["time_units_per_s"]), sig(r2["ms_per_step"]), wb])
    return table(["cells, box (h)", "window points", "ms/step (1 thread)", "us per cell",
                  "FFT pair ms", "FFT ratio", "peak MB", "units/s", "2 threads ms/step",
                  "whole box ms/step (dt 0.5, 1 thread)"], out)


def _units_per_s(results, **where):
    """Median and range of time units per second over the three whole-box runs."""
    v = [num(pick(read_csv(results, f), **where)["time_units_per_s"]) for f in THREE_RUNS]
    return statistics.median(v), min(v), max(v)


def t_throughput(results):
    tp = read_csv(results, "throughput.csv")
    tw = read_csv(results, "throughput_windows.csv")
    bench = read_csv(results, "bench.csv")

    def err(**where):
        r = pick(tp, method="spectral", h=1.0, **where)
        return sci(r["error"]), fixed(r["com_error"], 2)

    def ups(m, lo, hi, factor=1.0):
        s = f"{m * factor:.1f} ({lo * factor:.1f}-{hi * factor:.1f})"
        return s if factor == 1.0 else f"~{s}"

    f32 = _units_per_s(results, scene=PAPER_DT1, threads=1, dtype="float32")
    f64 = _units_per_s(results, scene=PAPER_DT1, threads=1, dtype="float64")
    out = []
    fd = pick(tp, method="fd")
    out.append(["finite differences (FD reference)", dt_str(fd["dt"]), sci(fd["error"]),
                fixed(fd["com_error"], 2), fixed(1 / num(fd["wall_s_per_time"]), 3),
                "the error to beat"])
    out.append(["SBDF1, implicit coupling, float32", "1", *err(scheme="sbdf1", dt=1.0,
                coupling="implicit", dtype="float32"), ups(*f32), ""])
    w = pick(tw, method="spectral", scheme="sbdf1", dt=1.0, dtype="float64", window=32.0)
    wb = pick(bench, scene="paper-window", dtype="float64")
    out.append(["SBDF1, implicit coupling, windows of 32, float64", "1", sci(w["error"]),
                fixed(w["com_error"], 2), sig(wb["time_units_per_s"]),
                "per-cell windows, one run (`bench.csv`)"])
    out.append(["SBDF1, implicit coupling, float32", "1.25", *err(scheme="sbdf1", dt=1.25,
                coupling="implicit", dtype="float32"), ups(*f32, factor=1.25),
                "the `dt = 1` step cost x 1.25"])
    out.append(["SBDF1, implicit coupling, float64", "1", *err(scheme="sbdf1", dt=1.0,
                coupling="implicit", dtype="float64"), ups(*f64), ""])
    out.append(["SBDF1, implicit coupling, float64 (shipped)", "0.5",
                *err(scheme="sbdf1", dt=0.5, coupling="implicit", dtype="float64"),
                ups(*_units_per_s(results, scene="paper", threads=1, dtype="float64")), ""])
    out.append(["SBDF2, implicit coupling, float64", "0.5",
                *err(scheme="sbdf2", dt=0.5, coupling="implicit", dtype="float64"),
                ups(*_units_per_s(results, scene="paper-sbdf2")), "at the spatial error floor"])
    out.append(["SBDF1, explicit coupling, float64", "0.25",
                *err(scheme="sbdf1", dt=0.25, coupling="explicit", dtype="float64"),
                ups(*f64, factor=0.25), "the `dt = 1` step cost x 0.25; the explicit "
                "coupling's largest safe step"])
    return table(["setting (h = 1, one core)", "dt", "error", "CoM error",
                  "units/s (median, range of 3 runs)", ""], out)


def t_throughput_all(results):
    """Every row of throughput.csv: error against the converged reference."""
    out = []
    for r in read_csv(results, "throughput.csv"):
        if r["method"] == "fd":
            continue
        ok = r["stable"] == "True" and math.isfinite(num(r["error"]))
        out.append([r["scheme"].upper(), r["coupling"], r["dtype"], dt_str(r["dt"]),
                    sci(r["error"]) if ok else "unstable",
                    fixed(r["com_error"], 2) if ok else ""])
    return table(["scheme", "coupling", "dtype", "dt", "error", "CoM error"], out)


def t_step_profile(results, name="step_profile.csv", least=0.05):
    """step_profile.csv: the windowed step's functions at one and at two threads, those
    above ``least`` ms at either, the whole step first and the unattributed rest last
    (``name``: another profile's file, the box's)."""
    rows = read_csv(results, name)
    out = []
    for r in rows:
        a, b = num(r["ms_1"]), num(r["ms_2"])
        first_or_last = r is rows[0] or r is rows[-1]
        if first_or_last or max(a, b) >= least:
            out.append([r["function"], f"{a:.3f}", f"{b:.3f}",
                        f"{num(r['speedup']):.2f}x" if r["speedup"] and r is not rows[-1]
                        else ""])
    return table(["function", "ms/step, 1 thread", "ms/step, 2 threads", "speed-up"], out)


def t_step_profile_one(results, name, least=0.1):
    """A one-thread profile (``validation/step_profile.py --threads 1``): each function
    above ``least`` ms, its share of the step, the transforms' callers named as such."""
    rows = read_csv(results, name)
    step = num(rows[0]["ms_1"])
    calls = {"model:_fields": "inverse transforms of phi and lap phi",
             "model:_explicit_fused_local": "inverse transforms of grad phi",
             "model:_forward": "forward transform of the rate"}
    out = []
    for r in rows:
        ms = num(r["ms_1"])
        if r is rows[0] or r is rows[-1] or ms >= least:
            what = calls.get(r["function"], "")
            out.append([r["function"], what, f"{ms:.2f}",
                        "" if r is rows[0] else f"{100 * ms / step:.0f} %"])
    return table(["function", "what", "ms/step", "of the step"], out)


def t_fft_threads(results):
    """fft_threads*.csv (one file a sitting): a batch's forward-inverse pair on one
    thread, on FFTW's two and as two one-thread halves at once."""
    out = []
    for path in sorted(results.glob("fft_threads*.csv")):
        sitting = path.stem.replace("fft_threads", "").lstrip("_") or "run1"
        for r in read_csv(results, path.name):
            out.append([sitting, r["geometry"], f"{r['cells']} x {r['side']}^2",
                        f"{num(r['ms_one_thread']):.2f}", f"{num(r['ms_fftw_two_threads']):.2f}",
                        f"{num(r['ms_two_halves']):.2f}", f"{num(r['speedup_fftw']):.2f}x",
                        f"{num(r['speedup_halves']):.2f}x"])
    return table(["sitting", "geometry", "batch", "ms, 1 thread", "ms, FFTW's 2 threads",
                  "ms, two halves at once", "FFTW's 2 threads", "two halves"], out)


def t_output_cost(results):
    """output_cost.csv: the writer's share of a sweep-like run, by tree (medians)."""
    rows = read_csv(results, "output_cost.csv")
    return table(["tree", "runs", "CPU ms per step (steps only)", "writer ms per frame",
                  "writer's share of the run"],
                 [[r["tree"], r["runs"], r["step_ms"], r["writer_ms_per_frame"],
                   f"{r['writer_percent']} %"] for r in rows])


def t_throughput_stabilised(results, name="throughput_stabilised.csv", window=False):
    """throughput_stabilised.csv: the larger steps on windows of 32, float64 (float32
    agrees to four digits in every row), against that sitting's FD reference
    (``name``: another sitting's file; ``window``: a column for the window)."""
    rows = read_csv(results, name)
    fd = num(pick(rows, method="fd")["error"])
    out = [["finite differences (FD reference)"] + ([""] if window else [])
           + ["", "0.05", sci(fd), fixed(pick(rows, method="fd")["com_error"], 2),
              "the error to beat"]]
    for r in rows:
        if r["method"] == "fd" or r["dtype"] != "float64":
            continue
        e = num(r["error"])
        ok = r["stable"] == "True" and math.isfinite(e)
        out.append([r["scheme"].upper()] + ([f"{num(r['window']):g}"] if window else [])
                   + [f"{num(r['stabiliser']):g}", dt_str(r["dt"]),
                      sci(e) if ok else "unstable", fixed(r["com_error"], 2) if ok else "",
                      ("below" if e <= fd else "above") if ok else ""])
    return table(["scheme"] + (["window"] if window else []) + [
        "stabiliser S", "dt", "error", "CoM error", "against the FD reference"], out)


def t_throughput_windows(results):
    rows = [r for r in read_csv(results, "throughput_windows.csv")
            if r["method"] == "spectral" and r["dtype"] == "float64"]
    windows = sorted({num(r["window"]) for r in rows})
    keys = []
    for r in rows:
        k = (r["scheme"], num(r["dt"]))
        if k not in keys:
            keys.append(k)
    out = []
    for scheme, dt in keys:
        out.append([f"{scheme.upper()}, {dt:g}"]
                   + [sci(pick(rows, scheme=scheme, dt=dt, window=w)["error"]) for w in windows])
    head = ["whole box" if w == 0 else f"W = {w:g}" for w in windows]
    return table(["scheme, dt"] + head, out)


def t_windows_stats(results):
    rows = read_csv(results, "windows_stats.csv")

    def pm(r, k, d):
        return f"{num(r[k]):.{d}f} +- {num(r[k + '_err']):.{d}f}"

    out = []
    for r in rows:
        if r["window"] == "box":
            label = "whole box"
        else:
            label = f"W = {num(r['window']):g}"
            if r["stopped"] not in ("", "-"):
                label += f" (stopped by the `{r['stopped'].replace(' at ', '` guard at ')}; " \
                         "averages to then)"
        out.append([label, pm(r, "speed", 4), pm(r, "vicsek", 3), pm(r, "area", 4),
                    pm(r, "deformation", 3), pm(r, "free_energy_per_cell", 3),
                    fixed(r["wall_s"], 0)])
    order = {"whole box": 0}
    out.sort(key=lambda row: (order.get(row[0], 1), "stopped" in row[0]))
    return table(["cells on", "mean speed", "Vicsek order", "area / pi R^2",
                  "deformation abs(D)", "F per cell", "wall s"], out)


# ---------------------------------------------------------------------------------------
# stability (validation/stability.py)

CASES = {"paper": "paper (the paper's monolayer)", "discs-R": "discs-R (discs of radius R)",
         "active": "active (`zeta = 0.1, alpha = 0.2`)", "thin": "thin (`lam = 1`)",
         "movie": "movie (800 cells on 200 x 200)"}


def _stability(results, name):
    rows = read_csv(results, name)
    cases = []
    for r in rows:
        if r["case"] not in cases:
            cases.append(r["case"])
    out = []
    for case in cases:
        cells = [CASES.get(case, case)]
        for scheme in ("sbdf1", "sbdf2", "cnab2"):
            runs = [r for r in rows if r["case"] == case and r["scheme"] == scheme]
            ok = [num(r["dt"]) for r in runs if r["status"] == "ok"]
            bad = sorted((r for r in runs if r["status"] != "ok"), key=lambda r: num(r["dt"]))
            s = f"{max(ok):g}" if ok else "-"
            if bad:
                b = bad[0]
                s += f" ({num(b['dt']):g}: {b['status']} at t = {num(b['t_fail']):g})"
            cells.append(s)
        out.append(cells)
    return table(["case", "sbdf1", "sbdf2", "cnab2"], out)


def t_stability_implicit(results):
    return _stability(results, "stability_implicit.csv")


def t_stability_explicit(results):
    return _stability(results, "stability.csv")


# ---------------------------------------------------------------------------------------
# validation (validation/speed_vs_error.py)

def t_space(results):
    rows = [r for r in read_csv(results, "speed_vs_error.csv") if r["study"] == "space"]
    hs = sorted({num(r["h"]) for r in rows}, reverse=True)
    keys = []
    for r in rows:
        if (r["scene"], r["velocity"]) not in keys:
            keys.append((r["scene"], r["velocity"]))
    out = []
    for scene, vel in keys:
        for method in ("spectral", "fd"):
            line = [f"{scene} ({vel})", "spectral" if method == "spectral" else "FD"]
            for h in hs:
                m = [r for r in rows if (r["scene"], r["velocity"], r["method"]) ==
                     (scene, vel, method) and num(r["h"]) == h]
                line.append(sci(m[0]["error"], 2) if m else "")
            out.append(line)
    return table(["scene", "method"] + [f"h = {h:g}" for h in hs], out)


def t_largest_stable(results):
    """Largest stable dt tried, by scheme and advection (the local formulation always
    advects pointwise, i.e. explicitly)."""
    rows = [r for r in read_csv(results, "speed_vs_error.csv") if r["study"] == "stability"]

    def method(r):
        if r["method"] == "fd":
            return "FD (Heun)"
        scheme, _, adv = r["scheme"].partition("/")
        return f"{scheme.upper()} {adv or 'explicit'}"

    methods = [f"{s} {a}" for s in ("SBDF1", "SBDF2", "CNAB2") for a in ("translate", "explicit")]
    methods.append("FD (Heun)")
    keys = []
    for r in rows:
        if (r["scene"], r["velocity"]) not in keys:
            keys.append((r["scene"], r["velocity"]))
    out = []
    for scene, vel in keys:
        line = [f"{scene} ({vel})"]
        for m in methods:
            f = [r for r in rows if (r["scene"], r["velocity"]) == (scene, vel) and method(r) == m]
            line.append(dt_str(f[0]["dt"]) if f else "-")
        out.append(line)
    return table(["scene"] + methods, out)


def t_local_dt(results):
    """The pointwise formulation: error against dt and the observed order
    (validation/local.py)."""
    rows = read_csv(results, "local_dt.csv")
    out = []
    for r in rows:
        if r["window"] == "fd":
            out.append(["FD reference, h = 1 (whole box)", "Heun", dt_str(r["dt"]),
                        sci(r["error"]), sig(r["com_error"]), ""])
            continue
        geom = f"windows of {num(r['window']):g}" if num(r["window"]) else "whole box"
        out.append([geom, r["scheme"].upper(), dt_str(r["dt"]), sci(r["error"]),
                    sig(r["com_error"]), fixed(r["order"], 2) if math.isfinite(num(r["order"]))
                    else ""])
    return table(["geometry", "scheme", "dt", "phi error", "CoM error", "order"], out)


def t_local_stability(results):
    """Largest dt that held 100 time units, per case and scheme (validation/local.py)."""
    rows = read_csv(results, "local_stability.csv")
    keys = []
    for r in rows:
        if (r["case"], r["window"]) not in keys:
            keys.append((r["case"], r["window"]))
    out = []
    for case, w in keys:
        line = [case, f"windows of {num(w):g}" if num(w) else "whole box"]
        for scheme in ("sbdf1", "sbdf2"):
            runs = [r for r in rows if (r["case"], r["window"], r["scheme"]) == (case, w, scheme)]
            ok = [num(r["dt"]) for r in runs if r["held"] == "True"]
            bad = sorted((r for r in runs if r["held"] != "True"), key=lambda r: num(r["dt"]))
            cell = f"{max(ok):g}" if ok else "-"
            if bad:
                cell += f" ({num(bad[0]['dt']):g}: {bad[0]['guard'].split(':')[0]})"
            line.append(cell)
        out.append(line)
    return table(["case", "geometry", "sbdf1", "sbdf2"], out)


def t_accuracy_guard(results):
    """The accuracy guard's step-doubling estimate against the true error
    (validation/accuracy_guard.py)."""
    rows = read_csv(results, "accuracy_guard.csv")
    out = []
    for r in rows:
        ok = r["status"] == "ok"
        out.append([r["scene"], r["scheme"].upper(), dt_str(r["dt"]), sci(r["estimate"], 2),
                    sci(r["estimate_max"], 2), sci(r["estimated"], 2),
                    sci(r["true"], 2) if ok else f"stopped: {r['status']}",
                    fixed(r["ratio"], 2) if ok else ""])
    T = dt_str(rows[0]["T"]) if rows else ""
    return table(["scene", "scheme", "dt", "estimate per unit time: mean", "max",
                  f"estimated error over {T}", f"true error at t = {T}", "ratio"], out)


def t_local_bench(results):
    """The pointwise formulation's step against the cell formulation's on the same
    geometry, from one bench run (bench_local_quick.csv), with the error of each setting
    where a study measured it (the ``error_measure`` column names the study)."""
    rows = read_csv(results, "bench_local_quick.csv")
    cell = {"box": pick(rows, scene="paper", dtype="float64", threads=1),
            "32x32": pick(rows, scene="paper-window", dtype="float64", threads=1)}
    out = []
    for r in rows:
        if not r["scene"].startswith("paper-local"):
            continue
        ref = cell[r["window"]]
        S = num(r.get("stabiliser", 0))
        out.append([r["scene"], "whole box" if r["window"] == "box" else f"windows {r['window']}",
                    r["scheme"].upper() + (f", S = {S:g}" if S else ""), dt_str(r["dt"]),
                    fixed(r["ms_per_step"], 1), fixed(r["ms_transforms"], 1),
                    fixed(ref["ms_per_step"], 1),
                    fixed(num(r["ms_per_step"]) / num(ref["ms_per_step"]), 2),
                    fixed(r["time_units_per_s"], 0),
                    sci(r.get("error")) + (f" ({r['error_measure']})" if r.get("error_measure")
                                          else "")])
    return table(["scene", "geometry", "scheme", "dt", "ms/step", "ms transforms",
                  "cell formulation ms/step (SBDF1)", "ratio", "time units/s", "error"], out)


def t_stabiliser(results):
    """Error against dt for each stabiliser S, up to the first rung that failed
    (validation/stabiliser.py), and the largest dt whose error is below the FD
    reference's (local_dt.csv's and throughput.csv's FD rows); float64, with the rungs
    measured apart (:func:`spectralcells.bench.stabiliser_rows`)."""
    from spectralcells.bench import stabiliser_rows

    rows = [r for r in stabiliser_rows(results) if r.get("dtype", "float64") == "float64"]
    fd = {"local": num(pick(read_csv(results, "local_dt.csv"), window="fd")["error"]),
          "cell": num(pick(read_csv(results, "throughput.csv"), method="fd", dtype="float64",
                           coupling="implicit")["error"])}
    dts = sorted({num(r["dt"]) for r in rows})
    keys = []
    for r in rows:
        k = (r["velocity"], r["scheme"], num(r["stabiliser"]))
        if k not in keys:
            keys.append(k)
    out = []
    for vel, scheme, S in keys:
        runs = {num(r["dt"]): r for r in rows
                if (r["velocity"], r["scheme"], num(r["stabiliser"])) == (vel, scheme, S)}
        line = [vel, scheme.upper(), f"{S:g}"]
        for dt in dts:
            r = runs.get(dt)
            if r is None:
                line.append("-")
            elif r["held"] == "True":
                line.append(sci(r["error"]))
            else:
                line.append(f"fails ({r['guard'].split(':')[0].replace('check ', '')})")
        good = [dt for dt, r in runs.items() if r["held"] == "True" and num(r["error"]) < fd[vel]]
        line.append(f"{max(good):g}" if good else "-")
        out.append(line)
    return table(["formulation", "scheme", "S"] + [f"dt = {d:g}" for d in dts]
                 + ["largest dt below the FD error"], out)


def t_stabiliser_statistics(results):
    """Long-run statistics against scheme, stabiliser and dt
    (validation/local_statistics.py)."""
    rows = read_csv(results, "local_statistics.csv")
    rows.sort(key=lambda r: (r["velocity"], num(r["zeta"]), r["scheme"], num(r["stabiliser"]),
                             num(r["dt"])))
    out = [[r["velocity"], r["zeta"], r["scheme"].upper(), r["stabiliser"], dt_str(r["dt"]),
            sig(r["rearrangement_rate"]), sig(r["deformation"]), sig(r["speed"]),
            sig(r["vicsek"], 2), fixed(r["wall_s"], 0), r["status"]] for r in rows]
    return table(["formulation", "zeta", "scheme", "S", "dt", "rate", "D", "V", "V_a",
                  "wall s", "status"], out)


def t_cells_1e4(results):
    """A layer of 10^4 cells on windows against the paper's 233, from one sitting
    (bench_cells_1e4.csv)."""
    rows = read_csv(results, "bench_cells_1e4.csv")
    return table(["cells", "box", "window", "ms/step", "ns per cell point", "peak MB"],
                 [[r["cells"], r["grid"], r["window"], fixed(r["ms_per_step"], 1),
                   fixed(r["ns_per_cell_point"], 0), fixed(r["peak_mb"], 0)] for r in rows])


def t_targets(results):
    """The second performance round's targets, each against the best measured figure
    and the committed table it comes from: the quick bench (bench_quick_run5.csv), the
    whole protocols (threads.csv), the layers' sizes (cells_scaling.csv,
    bench_cells_1e4.csv) and the accuracy of larger steps (throughput_stabilised.csv)."""
    quick = read_csv(results, "bench_quick_run5.csv")
    threads = read_csv(results, "threads.csv")
    scaling = read_csv(results, "cells_scaling.csv")
    # the quietest sitting of the layer of 10^4 cells (bench_cells_1e4.csv's is another)
    big = min((r for r in read_csv(results, "bench_cells_1e4.csv") + scaling
               if int(r["cells"]) == 10000), key=lambda r: num(r["ms_per_step"]))
    steps = read_csv(results, "throughput_stabilised.csv")

    def protocol(case):
        return num(pick(threads, case=case)["wall_s"])

    def window(dtype, threads, scheme="sbdf1", scene="paper-window", stabiliser=0):
        return pick(quick, scene=scene, dtype=dtype, threads=threads, scheme=scheme,
                    stabiliser=stabiliser)

    def yes(ok):
        return "met" if ok else "not met"

    local = protocol("protocol local, dt = 2.5, float32, one OpenMP runtime")
    rigid = protocol("protocol cell, the same sitting as the SBDF1 stabilised row")
    rigid2 = min(num(r["wall_s"]) for r in threads
                 if r["case"].startswith("protocol cell-sbdf1-stabilised, float32, alternated"))
    one, two = window("float64", 1), window("float64", 2)
    l1 = window("float32", 1, "sbdf2", "paper-local-window", 0.5)
    l2 = window("float32", 2, "sbdf2", "paper-local-window", 0.5)
    per_cell = {int(r["cells"]): num(r["ns_per_cell_point"]) for r in scaling}
    fd = num(next(r for r in steps if r["method"] == "fd")["error"])
    below = [r for r in steps if r["method"] == "spectral" and r["scheme"] == "sbdf1"
             and num(r["stabiliser"]) == 0
             and r["error"] not in ("", "nan") and num(r["error"]) < fd]
    rows = [
        ["whole protocol, local formulation (stabilised SBDF2, dt 2.5, float32, two threads)",
         "<= 60 s", f"{local:g} s", yes(local <= 60), "threads"],
        ["whole protocol, rigid cells (SBDF1, dt 1, two threads)", "<= 60 s",
         f"{rigid:g} s; {rigid2:g} s stabilised at dt 2 on windows of 36 (float32, at the "
         "FD reference's error, not below it)", yes(min(rigid, rigid2) <= 60), "threads"],
        ["windowed step over an FFT pair, one thread (rigid, float64)", "<= 3",
         fixed(one["fft_ratio"], 1), yes(num(one["fft_ratio"]) <= 3), "windows-quick"],
        ["two threads against one, windows", ">= 1.8x",
         f"{num(one['ms_per_step']) / num(two['ms_per_step']):.2f}x rigid, "
         f"{num(l1['ms_per_step']) / num(l2['ms_per_step']):.2f}x local (float32)",
         yes(min(num(one["ms_per_step"]) / num(two["ms_per_step"]),
                 num(l1["ms_per_step"]) / num(l2["ms_per_step"])) >= 1.8), "windows-quick"],
        ["per-cell cost at 3728 cells against 233", "<= 1.2x",
         f"{per_cell[3728] / per_cell[233]:.2f}x", yes(per_cell[3728] / per_cell[233] <= 1.2),
         "cells-scaling"],
        ["a layer of 10^4 cells on windows", "runs, < 4 GB",
         f"{fixed(big['ms_per_step'], 0)} ms/step, {fixed(big['peak_mb'], 0)} MB",
         yes(num(big["peak_mb"]) < 4096), "cells-scaling, cells-1e4"],
        ["largest accurate dt on windows, rigid SBDF1", "measured",
         f"{max(num(r['dt']) for r in below):g} by error over 20 time units; 1 holds the "
         "protocol", "met", "throughput-stabilised"],
    ]
    return table(["target", "goal", "best measured", "status", "table"], rows)


def t_cells_scaling(results):
    """The windowed step per cell at 233, 3728 and 10^4 cells, one quiet sitting
    (cells_scaling.csv, ``validation/cells_scaling.py``)."""
    rows = read_csv(results, "cells_scaling.csv")
    base = num(rows[0]["ns_per_cell_point"])
    return table(["cells", "box", "window", "ms/step", "ns per cell point",
                  "per cell, against 233", "FFT ratio", "peak MB"],
                 [[r["cells"], r["grid"], r["window"], sig(r["ms_per_step"]),
                   fixed(r["ns_per_cell_point"], 1),
                   f"{num(r['ns_per_cell_point']) / base:.2f}x", fixed(r["fft_ratio"], 1),
                   fixed(r["peak_mb"], 0)] for r in rows])


def t_threads(results):
    """Two threads against one and the whole protocol, from one quiet sitting
    (threads.csv, ``validation/threads.py --csv``)."""
    rows = read_csv(results, "threads.csv")
    return table(["case", "numba layer (OpenMP's waiting)", "threads", "ms/step, 1 thread",
                  "ms/step, T threads",
                  "speed-up", "runs", "wall s", "time units / s"],
                 [[r["case"], r["layer"], r["threads"], r["ms_step_1"], r["ms_step_T"],
                   r["speedup"] and f"{float(r['speedup']):.2f}x", r["runs"], r["wall_s"],
                   r["units_per_s"]] for r in rows])


def t_pass_costs(results, name="pass_costs.csv"):
    """The windowed step's passes alone and in the step, cold and hot, from one sitting
    (pass_costs.csv, ``validation/pass_costs.py``)."""
    rows = read_csv(results, name)
    return table(["measured", "pass", "formulation", "us", "us, repeated at once (hot)"],
                 [[r["study"], r["pass"], r["formulation"], r["us_median"], r["us_hot"]]
                  for r in rows])


def t_scatter_after_transform(results):
    """The box's scatter on one and two threads after each kind of inverse transform,
    with one OpenMP runtime and with two (``validation/scatter_after_transform.py``)."""
    rows = read_csv(results, "scatter_after_transform.csv")
    one = {(r["runtimes"], r["before"]): num(r["us_median"]) for r in rows
           if r["threads"] == "1"}
    return table(["OpenMP runtimes", "before the scatter", "us, 1 thread", "us, 2 threads",
                  "speed-up"],
                 [[r["runtimes"], r["before"], f"{one[(r['runtimes'], r['before'])]:g}",
                   r["us_median"],
                   f"{one[(r['runtimes'], r['before'])] / num(r['us_median']):.2f}x"]
                  for r in rows if r["threads"] == "2"])


def t_windows_quick(results):
    """The windowed rows of the latest quick bench (bench_quick_run5.csv), with the error
    of each setting where a study measured it."""
    rows = [r for r in read_csv(results, "bench_quick_run5.csv") if r["window"] != "box"]
    out = []
    for r in rows:
        S = num(r.get("stabiliser", 0))
        scheme = r["scheme"].upper() + (f", S = {S:g}" if S else "")
        out.append([r["scene"], r["dtype"], r["threads"], scheme, dt_str(r["dt"]),
                    sig(r["ms_per_step"]), fixed(r["fft_ratio"], 1),
                    fixed(r["time_units_per_s"]), fixed(r["peak_mb"], 0),
                    sig(r["error"]) if math.isfinite(num(r["error"])) else ""])
    return table(["scene", "dtype", "threads", "scheme", "dt", "ms/step", "FFT ratio",
                  "units/s", "peak MB", "error"], out)


def t_ab_step(results):
    """Alternated fresh-process A/B of the windowed step between two commits
    (ab_step.csv, ``validation/ab_step.py --csv``)."""
    rows = read_csv(results, "ab_step.csv")
    return table(["case", "A", "B", "ms/step A", "ms/step B", "B against A", "runs",
                  "steps a run", "clock"],
                 [[r["case"], r["tree_a"], r["tree_b"], r["ms_a"], r["ms_b"],
                   f"{float(r['ms_a']) / float(r['ms_b']):.2f}x faster", r["runs"],
                   r.get("steps", ""), r.get("clock", "")]
                  for r in rows])


def t_range_check(results):
    """A squeezed cell's phi against its bulk value, per restarted run and step
    (range_check.csv, ``validation/range_check.py``)."""
    import statistics

    rows = read_csv(results, "range_check.csv")
    out = []
    for key in dict.fromkeys((r["run"], r["dt"]) for r in rows):
        rs = [r for r in rows if (r["run"], r["dt"]) == key]
        pm = [num(r["phi_max"]) for r in rs]
        gap = [num(r["phi_max"]) - num(r["bulk_value_of_that_cell"]) for r in rs]
        out.append([key[0], dt_str(key[1]), f"{rs[0]['time']}-{rs[-1]['time']}", str(len(rs)),
                    fixed(max(pm), 3), str(sum(p > 1.5 for p in pm)),
                    f"{statistics.mean(gap):+.3f} +- {statistics.pstdev(gap):.3f}",
                    fixed(max(abs(g) for g in gap), 3),
                    fixed(min(num(r["area_min"]) for r in rs), 3),
                    fixed(min(num(r["phi_min"]) for r in rs), 3)])
    return table(["run (stopped at dt = 0.5)", "dt", "t", "frames", "largest phi",
                  "frames above 1.5", "largest phi less its cell's bulk value, mean +- sd",
                  "largest gap", "smallest area / pi R^2", "smallest phi"], out)


def t_leak_check(results):
    """The leak check's measure and the most squeezed cell, per restarted run and step
    (leak_check.csv, ``validation/range_check.py --csv``)."""
    rows = read_csv(results, "leak_check.csv")
    out = []
    for key in dict.fromkeys((r["run"], r["dt"]) for r in rows):
        rs = [r for r in rows if (r["run"], r["dt"]) == key]
        worst = max(rs, key=lambda r: num(r["leak_max"]))
        small = min(rs, key=lambda r: num(r["area_min"]))
        out.append([key[0], dt_str(key[1]), f"{rs[0]['time']}-{rs[-1]['time']}", str(len(rs)),
                    f"{fixed(worst['leak_max'], 3)} (t = {worst['time']}, cell "
                    f"{worst['cell_of_leak_max']} at {fixed(worst['area_of_leak_cell'], 2)} pi R^2)",
                    fixed(statistics.median(num(r["leak_max"]) for r in rs), 3),
                    str(sum(num(r["leak_max"]) > 0.2 for r in rs)),
                    f"{fixed(small['area_min'], 3)} (t = {small['time']})",
                    fixed(statistics.median(num(r["area_min"]) for r in rs), 3),
                    str(sum(num(r["area_min"]) < 0.3 for r in rs))])
    return table(["run", "dt", "t", "frames", "largest leak fraction", "median leak fraction",
                  "frames above 0.2", "smallest area / pi R^2", "median smallest area",
                  "frames below 0.3"], out)


def t_refine_check(results):
    """A stopped run continued on its own grid and on one of half the spacing, every 2
    time units (refine_check.csv, ``validation/refine_check.py``): the range of phi,
    the smallest cell and the sub-steps, over the whole stretch and its second half."""
    rows = read_csv(results, "refine_check.csv")
    out = []
    for key in dict.fromkeys((r["run"], r["spacing"]) for r in rows):
        rs = [r for r in rows if (r["run"], r["spacing"]) == key]
        late = rs[len(rs) // 2:]
        out.append([key[0], key[1], f"{rs[0]['time']}-{rs[-1]['time']}",
                    fixed(min(num(r["phi_min"]) for r in rs), 3),
                    fixed(min(num(r["phi_min"]) for r in late), 3),
                    fixed(max(num(r["phi_max"]) for r in rs), 3),
                    fixed(min(num(r["area_min"]) for r in rs), 3),
                    fixed(min(num(r["area_min"]) for r in late), 3),
                    str(sum(int(num(r["substeps"])) for r in rs))])
    return table(["run (from its state at the first time less 2)", "h", "t", "smallest phi",
                  "smallest phi, second half", "largest phi", "smallest area / pi R^2",
                  "smallest area, second half", "extra sub-steps"], out)


TABLES = {
    "refine-check": t_refine_check,
    "pass-costs": t_pass_costs,
    "range-check": t_range_check,
    "leak-check": t_leak_check,
    "pass-costs-solve": lambda results: t_pass_costs(results, "pass_costs_solve.csv"),
    "windows-quick": t_windows_quick,
    "scatter-after-transform": t_scatter_after_transform,
    "ab-step": t_ab_step,
    "threads": t_threads,
    "cells-1e4": t_cells_1e4,
    "cells-scaling": t_cells_scaling,
    "targets": t_targets,
    "stabiliser": t_stabiliser,
    "stabiliser-statistics": t_stabiliser_statistics,
    "local-bench": t_local_bench,
    "accuracy-guard": t_accuracy_guard,
    "local-dt": t_local_dt,
    "local-stability": t_local_stability,
    "bench": t_bench,
    "scaling": t_scaling,
    "bench-runs": t_bench_runs,
    "windows-bench": t_windows_bench,
    "throughput": t_throughput,
    "throughput-all": t_throughput_all,
    "throughput-windows": t_throughput_windows,
    "throughput-stabilised": t_throughput_stabilised,
    "throughput-stabilised-w36": lambda results: t_throughput_stabilised(
        results, "throughput_stabilised_w36.csv", window=True),
    "step-profile": t_step_profile,
    "step-profile-union": lambda results: t_step_profile(results, "step_profile_union.csv"),
    "step-profile-box": lambda results: t_step_profile(results, "step_profile_box.csv", 0.1),
    "step-profile-local-h05": lambda results: t_step_profile_one(
        results, "step_profile_local_h05_w64.csv"),
    "fft-threads": t_fft_threads,
    "output-cost": t_output_cost,
    "windows-stats": t_windows_stats,
    "stability-implicit": t_stability_implicit,
    "stability-explicit": t_stability_explicit,
    "space": t_space,
    "largest-stable": t_largest_stable,
}


# ---------------------------------------------------------------------------------------

def render(text: str, results: Path, source: str = "", tables: dict | None = None) -> str:
    """``text`` with every marked table regenerated by ``tables[name](results)``
    (default :data:`TABLES`)."""
    tables = TABLES if tables is None else tables

    def sub(m):
        name = m.group("name")
        if name not in tables:
            raise SystemExit(f"{source}: unknown table {name!r}; known: {', '.join(tables)}")
        return m.group(1) + tables[name](results) + m.group(4)
    return MARKER.sub(sub, text)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=ROOT,
                   help="repository root holding docs/ and validation/results/")
    p.add_argument("--check", action="store_true",
                   help="rewrite nothing; exit 1 if a table is out of date")
    a = p.parse_args(argv)
    results = a.root / "validation" / "results"
    stale = []
    for md in sorted((a.root / "docs").glob("*.md")):
        old = md.read_text()
        new = render(old, results, str(md))
        if new != old:
            stale.append(md)
            if not a.check:
                md.write_text(new)
    for md in stale:
        print(f"{'out of date' if a.check else 'updated'}: {md.relative_to(a.root)}")
    return 1 if (a.check and stale) else 0


if __name__ == "__main__":
    sys.exit(main())
