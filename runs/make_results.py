"""Figures and tables of runs/RESULTS.md from the committed results in runs/results/*.csv.

    .venv/bin/python runs/make_results.py           # runs/figures/*_full.png, RESULTS.md tables
    .venv/bin/python runs/make_results.py --check   # exit 1 if a table in RESULTS.md is stale

The CSVs hold one row per full-protocol run (``spectralcells sweep`` writes them as runs
finish; ``runs/discrepancy.py`` writes the ones derived from the stored runs). Points
are averaged over seeds: mean and standard error ``s / sqrt(n)`` (blank for one seed).
Tables sit between ``<!-- table:NAME -->`` and ``<!-- /table -->`` in RESULTS.md, as
in docs/ (``docs/make_tables.py`` formats them).
"""
from __future__ import annotations

import argparse
import csv
import functools
import math
import re
import statistics
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

from make_tables import dt_str, num, render, sig, table  # noqa: E402

RESULTS = ROOT / "runs" / "results"
SWEEPS = ROOT / "runs" / "sweeps"
FIGURES = ROOT / "runs" / "figures"
OBS = ("rearrangement_rate", "deformation", "speed", "vicsek")
LABELS = {"rearrangement_rate": "rearrangement rate", "deformation": "deformation D",
          "speed": "speed V", "vicsek": "Vicsek order V_a"}
PAPER_CELLS = 233
# the rate thresholds for 233 cells: the paper's, and its count read per sub-step of 0.1
THRESHOLDS = (0.15, 1.5)
# the sweeps of the zeta line (Figs. 4c, 5a, 6b, 6d): both formulations, all polarity rules
# (the local line's zeta = 0.04 and 0.06 on windows of 64 at h = 0.5, the grid those
# points need in this formulation, 3000 time units sampled from 1000: their tries at
# h = 1, all stopped, are zeta_line_local_strong.csv; the whole box at h = 0.5,
# zeta_line_local_strong_h05.csv, is the windows' reference, set beside them in
# table box_check_local_strong, not averaged into the line)
ZETA_SWEEPS = ("zeta_line", "zeta_line_rules", "zeta_line_local", "zeta_line_local_w48",
               "zeta_line_local_strong", "zeta_line_local_strong_h05_w64",
               "zeta_line_local_rules", "zeta_line_local_rules_w48")
# the alpha line at zeta = 0.005 (Figs. 5c, 6a, 6c): rigid cells; the local formulation at
# dt = 1 and 0.5
ALPHA_SWEEPS = ("alpha_line_zeta0.005", "alpha_line_local_zeta0.005", "alpha_line_local_strong")
# zeta = 0.06: the alpha line (Figs. 4d, 5d) and the omega line (Fig. 5b) (rigid cells on
# windows of 48, t = 10000-30000; the local formulation at h = 0.5 and dt = 0.25,
# t = 1000-2000, on windows of 64: alpha_line_local_zeta0.06_h05_dt0.25.toml says why;
# its tries on the paper's h = 1, every one stopped, are alpha_line_local_zeta0.06_box.csv,
# and at h = 0.5, dt = 0.5 alpha_line_local_zeta0.06_h05.csv). The whole box at h = 0.5
# (alpha_line_local_zeta0.06_h05_dt0.25.csv) is the windows' reference, to be set beside
# them, not averaged with them into the line's points.
# (alpha_line_local_zeta0.06_rules: the velocity and Brownian rules at alpha = 0.1, whose
# alpha = 0 is the shape rule's: there the polarity does not act on the cells)
STRONG_ALPHA_SWEEPS = ("alpha_line_zeta0.06", "alpha_line_local_zeta0.06_h05_w64",
                       "alpha_line_local_zeta0.06_rules")
OMEGA_SWEEPS = ("omega_line", "omega_line_local_h05_w64")


def local_strong():
    """Why the local formulation has no zeta = 0.06 lines: the guard that stops its
    point at each step tried (runs/guard_check.py's rows), and the sub-stepped tries on
    the paper's grid (alpha_line_local_zeta0.06_box.csv)."""
    rows = [r for r in read("guard_check") if r["sweep"] == "zeta_line_local_strong"
            and "model.zeta=0.06" in r["point"].split()]
    if not rows:
        return "not run at full size"
    stops = []
    for r in rows:
        sets = dict(kv.split("=", 1) for kv in r["set"].split())
        dt = f"dt = {sets['time.dt']}" if "time.dt" in sets else "the file's step"
        where = ("the whole box" if sets.get("numerics.window") == "0"
                 else f"windows of {sets.get('numerics.window', '48')}")
        if "numerics.dtype" in sets:
            where += f" in {sets['numerics.dtype']}"
        m = re.search(r"is (-?\d+) % off", r["message"])
        what = f"a cell at {100 + int(m.group(1))} % of pi R^2, " if m else ""
        stops.append(f"{where}, {dt}: {r['check']} check, {what}t = {r['time']}"
                     if r["check"] else f"{where}, {dt}: ran")
    text = f"not run at full size: {'; '.join(stops)} (runs/guard_check.py)"
    tries = read("alpha_line_local_zeta0.06_box")
    if tries:
        stopped = sum(r["state"] == "diverged" for r in tries)
        text += (f"; the whole box with sub-steps, dt = 0.5: {stopped} of {len(tries)} runs "
                 "stopped by squeezed cells that a grid of half the spacing resolves "
                 "(section \"The `zeta = 0.06` lines\")")
    return text


def read(name: str) -> list[dict]:
    p = RESULTS / f"{name}.csv"
    if not p.exists():
        return []
    with open(p, newline="") as fh:
        return list(csv.DictReader(fh))


def mean_se(values):
    v = [x for x in (num(y) for y in values) if math.isfinite(x)]
    if not v:
        return math.nan, math.nan, 0
    m = statistics.fmean(v)
    se = statistics.stdev(v) / math.sqrt(len(v)) if len(v) > 1 else math.nan
    return m, se, len(v)


def points(rows, x, by=("model.velocity", "model.polarity.mode")):
    """``{(group, x value): [rows]}`` over seeds; ``group`` the values of ``by``."""
    out = defaultdict(list)
    for r in rows:
        out[(tuple(r.get(k, "") for k in by), num(r[x]))].append(r)
    return dict(sorted(out.items(), key=lambda kv: (kv[0][0], kv[0][1])))


def pm(m, se, digits=3):
    if not math.isfinite(m):
        return ""
    return sig(m, digits) + (f" ± {sig(se, 2)}" if math.isfinite(se) else "")


def states(rs):
    c = defaultdict(int)
    for r in rs:
        c[r.get("state", "")] += 1
    return ", ".join(f"{k} {v}" if len(c) > 1 else k for k, v in sorted(c.items()))


def windows_of(rs):
    """The windows the finished seeds of a point ran on, ``"32"`` or ``"32, 32, 48"``
    where they differ, with the grid spacing where it is not the paper's 1 (``"64 at
    h = 0.5"``; blank without a ``numerics.window`` column), and each seed's step where
    they ran at different ones (``"64 at h = 0.5 (dt = 0.125)"``)."""
    done = [r for r in rs if r.get("state") != "diverged" and r.get("numerics.window")]
    steps = {num(r["time.dt"]) for r in done if r.get("time.dt")}

    def label(r):
        h = num(r.get("domain.spacing") or "1")
        return (f"{num(r['numerics.window']):g}" + ("" if h == 1 else f" at h = {h:g}")
                + (f" (dt = {num(r['time.dt']):g})" if len(steps) > 1 and r.get("time.dt")
                   else ""))

    w = [(num(r["numerics.window"]), label(r)) for r in done]
    if not w:
        return ""
    return w[0][1] if len(set(w)) == 1 else ", ".join(lab for _, lab in sorted(w))


def by_rate(rate, threshold=THRESHOLDS[0]):
    """``"jammed"`` or ``"liquid"`` by a (mean) rate against ``threshold``; ``""`` for no
    rate (every seed stopped)."""
    return "" if not math.isfinite(rate) else "jammed" if rate < threshold else "liquid"


def t_line(rows, x, xlabel):
    body = []
    show_windows = any(r.get("numerics.window") for r in rows)
    for (group, xv), rs in points(rows, x).items():
        ran = [r for r in rs if r.get("state") != "diverged"]
        cells = [group[0], group[1], f"{xv:g}", str(len(ran))]
        if show_windows:
            cells.append(windows_of(rs))
        for o in OBS:
            cells.append(pm(*mean_se(r[o] for r in rs)[:2]))
        rate = mean_se(r["rearrangement_rate"] for r in rs)[0]
        cells.append(by_rate(rate))
        cells.append(states(rs))
        body.append(cells)
    return table(["velocity", "polarity", xlabel, "seeds"] + (["windows"] if show_windows
                                                              else [])
                 + ["rate (cells/time)", "D", "V", "V_a", "by the rate", "state label"], body)


@functools.lru_cache(maxsize=None)
def _sweep_set(sweep: str) -> dict:
    """The ``[set]`` of ``runs/sweeps/SWEEP.toml`` (empty without the file), with what
    its ``base`` gives it, read once: the tables ask it key by key and row by row."""
    from spectralcells._toml import tomllib
    from spectralcells.sweep import resolved_set

    p = ROOT / "runs" / "sweeps" / f"{sweep}.toml"
    return resolved_set(p, tomllib.loads(p.read_text())) if p.is_file() else {}


def set_value(sweep: str, key: str):
    """``key``'s value in the ``[set]`` of ``runs/sweeps/SWEEP.toml`` (``None``)."""
    return _sweep_set(sweep).get(key)


def rows_with_set(names, keys):
    """The rows of the sweeps ``names``, each with ``keys`` that it has no value of (a
    key the sweep sets for all its runs is not a column of its CSV) taken from its
    sweep's ``[set]`` where that sets them."""
    def text(v):
        return f"{v:g}" if isinstance(v, (int, float)) else str(v)

    out = []
    for name in names:
        swept = {k: set_value(name, k) for k in keys}
        for r in read(name):
            out.append({**r, **{k: text(v) for k, v in swept.items()
                                if v is not None and not r.get(k)}})
    return out


def zeta_rows():
    """The zeta lines' rows, each with the window it ran on (``numerics.window``: its
    row's where a ``[[where]]`` set it, else its sweep's ``[set]``) and, where its sweep
    sets one, the grid spacing (``domain.spacing``) and the step (``time.dt``)."""
    return rows_with_set(ZETA_SWEEPS, ("numerics.window", "domain.spacing", "time.dt"))


def t_zeta_line(_):
    rows = zeta_rows()
    return t_line(rows, "model.zeta", "zeta") if rows else "(no runs yet)\n"


def t_discrepancy(_):
    rows = read("discrepancy")
    if not rows:
        return "(not computed yet)\n"
    cols = [k for k in rows[0] if k not in ("run",)]
    return table(cols, [[r[k] if k in ("seeds", "model.zeta") or not math.isfinite(num(r[k]))
                         else sig(r[k], 3) for k in cols] for r in rows])


def t_fig4ab(_):
    rows = read("fig4ab")
    if not rows:
        return "(not run yet)\n"
    return table(["velocity", "caption's state", "alpha", "zeta", "rate", "D", "V", "V_a",
                  "by the rate", "mean net displacement (diameters)", "largest"],
                 [[r["model.velocity"], r["case"], r["model.alpha"], r["model.zeta"],
                   sig(r["rearrangement_rate"]), sig(r["deformation"]), sig(r["speed"]),
                   sig(r["vicsek"], 2),
                   by_rate(num(r["rearrangement_rate"])),
                   sig(r["net_displacement_diameters"]),
                   sig(r["max_net_displacement_diameters"])] for r in rows])


def t_box_check(_):
    """Whole-box runs against the windows' seeds at the same point."""
    box = read("zeta_line_box")
    if not box:
        return "(not run yet)\n"
    win = points(read("zeta_line"), "model.zeta")
    body = []
    for r in box:
        if r.get("state") == "diverged":
            continue
        key = ((r["model.velocity"], r["model.polarity.mode"]), num(r["model.zeta"]))
        ws = win.get(key, [])
        line = [r["model.zeta"], str(len(ws))]
        for o in OBS:
            m, se, _ = mean_se(w[o] for w in ws)
            seed1 = [w for w in ws if w["seed"] == r["seed"]]
            line += [sig(r[o]), pm(m, se), sig(seed1[0][o]) if seed1 else ""]
        body.append(line)
    head = ["zeta", "window seeds"]
    for o in ("rate", "D", "V", "V_a"):
        head += [f"{o}: box", f"{o}: windows, mean ± se", f"{o}: windows, same seed"]
    return table(head, body)


def compare(reference, other, x="model.zeta"):
    """Two sets of runs of the same scene, point by point along ``x``: each observable's
    seed mean ± standard error in both, and their difference over the combined error
    (``|a - b| / sqrt(se_a^2 + se_b^2)``: about 2 or more is a difference the seeds
    resolve). Only the points both have."""
    ref, oth = points(ran(reference), x, by=()), points(ran(other), x, by=())
    body = []
    for key in sorted(set(ref) & set(oth), key=lambda k: k[1]):
        line = [f"{key[1]:g}", f"{len(ref[key])} / {len(oth[key])}"]
        for o in OBS:
            a, sa, _ = mean_se(r[o] for r in ref[key])
            b, sb, _ = mean_se(r[o] for r in oth[key])
            z = abs(a - b) / math.hypot(sa, sb) if math.isfinite(sa) and math.isfinite(sb) \
                and math.hypot(sa, sb) > 0 else math.nan
            line += [pm(a, sa), pm(b, sb), "" if not math.isfinite(z) else f"{z:.1f}"]
        body.append(line)
    return body


def compare_table(reference, other, names):
    body = compare(reference, other)
    if not body:
        return "(not run yet)\n"
    head = ["zeta", "seeds"]
    for o in ("rate", "D", "V", "V_a"):
        head += [f"{o}: {names[0]}", f"{o}: {names[1]}", f"{o}: difference / error"]
    return table(head, body)


def t_box_check_local(_):
    """The local formulation's windows of 32 (58 cells) against the whole box."""
    return compare_table(read("box_check_local"), read("size_local_58"),
                         ("whole box", "windows of 32"))


def t_grid_local(_):
    """The local line's zeta = 0.03 on the paper's grid and on half its spacing
    (``zeta_grid_local.toml``: the step, the windows and the protocol held fixed, so
    that only ``h`` differs), seed by seed set against each other."""
    rows = rows_with_set(("zeta_grid_local",), ("model.zeta",))
    by_h = {h: [r for r in rows if num(r.get("domain.spacing", "")) == h] for h in (1.0, 0.5)}
    return compare_table(by_h[1.0], by_h[0.5], ("h = 1", "h = 0.5"))


def t_stabilised(_):
    """The local zeta line at the stabilised SBDF2's dt = 2 against its dt = 1."""
    return compare_table(read("zeta_line_local"), read("zeta_line_local_s05"),
                         ("dt = 1", "dt = 2, S = 0.5"))


def t_polar(_):
    """The local zeta line at alpha = 0.0213 (a rigid cell's polar drive at 0.01)
    against its alpha = 0.01."""
    return compare_table(read("zeta_line_local"), read("zeta_line_local_polar"),
                         ("alpha = 0.01", "alpha = 0.0213"))


def dpol_numerics(r):
    """The step a D_pol run took: its row's ``time.dt``, ``numerics.stabiliser`` where a
    ``[[where]]`` recorded them, else its sweep's ``[set]``."""
    dt = r.get("time.dt") or set_value("zeta_line_local_dpol", "time.dt")
    s = r.get("numerics.stabiliser") or set_value("zeta_line_local_dpol",
                                                  "numerics.stabiliser")
    return f"SBDF2, dt = {num(dt):g}" + (f", S = {num(s):g}" if num(s) else "")


def t_dpol(_):
    rows = read("zeta_line_local_dpol")
    if not rows:
        return "(not run yet)\n"
    body = []
    for (group, zeta), rs in points(rows, "model.zeta", by=("model.polarity.D_pol",)).items():
        r = rs[0]
        body.append([group[0], f"{zeta:g}", dpol_numerics(r),
                     "stopped" if r.get("state") == "diverged" else "1"]
                    + [sig(r[o]) if r.get("state") != "diverged" else "" for o in OBS]
                    + ["" if r.get("state") == "diverged" else
                       by_rate(num(r["rearrangement_rate"]))])
    # the control of a point a [[where]] moved to the step of the local line on windows
    # of 48 (SBDF2, no stabiliser): that line at D_pol = 0.005, the same numerics
    w48_dt = set_value("zeta_line_local_w48", "time.dt")
    moved = {num(r["model.zeta"]) for r in rows if r.get("time.dt")
             and num(r["time.dt"]) == w48_dt and not num(r.get("numerics.stabiliser") or 0)}
    for (_, zeta), rs in points(ran(read("zeta_line_local_w48")), "model.zeta", by=()).items():
        if zeta in moved:
            body.append(["0.005 (`zeta_line_local_w48`)", f"{zeta:g}", f"SBDF2, dt = {w48_dt:g}",
                         str(len(rs))] + [pm(*mean_se(r[o] for r in rs)[:2]) for o in OBS]
                        + [by_rate(mean(rs, "rearrangement_rate"))])
    return table(["D_pol", "zeta", "step", "seeds", "rate", "D", "V", "V_a", "by the rate"],
                 body)


def t_window_check(_):
    rows = read("window_check")
    box = [r for r in read("zeta_line_box") if num(r["model.zeta"]) == 0.005]
    win = [r for r in read("zeta_line") if num(r["model.zeta"]) == 0.005]
    body = [["whole box (float32)", "SBDF1", "1", "1"] + [sig(box[0][o]) for o in OBS]] \
        if box else []
    body += [["windows of 32", "SBDF1", "1", "1"] + [sig(w[o]) for o in OBS]
             for w in win if w["seed"] == "1"]
    body += [[r["geometry"].replace("windows 32", "windows of 32"), r["time.scheme"].upper(),
              dt_str(r["time.dt"]), r["seed"]] + [sig(r[o]) for o in OBS] for r in rows]
    for scheme, dt, runs in (("SBDF1", "1", win),
                             ("SBDF2", "1", [r for r in rows if r["time.scheme"] == "sbdf2"])):
        if len(runs) > 1:
            body.append([f"windows of 32, mean ± se of {len(runs)} seeds", scheme, dt, ""]
                        + [pm(*mean_se(r[o] for r in runs)[:2]) for o in OBS])
    return table(["geometry", "scheme", "dt", "seed", "rate", "D", "V", "V_a"], body) \
        if body else "(not run yet)\n"


def t_window_size(_):
    """The rigid zeta lines' points run on windows of 32 (``zeta_line_w32.csv``: the
    runs that finished there before the lines' ``[[where]]`` moved ``zeta >= 0.02`` to
    48) against the same points on 48, seeds averaged."""
    small = ran(read("zeta_line_w32"))
    if not small:
        return "(not run yet)\n"
    large = [r for r in ran(zeta_rows()) if r.get("numerics.window") == "48"
             and r["model.velocity"] == "cell"]
    body = []
    for (group, zeta), rs in points(small, "model.zeta").items():
        big = [r for r in large if r["model.polarity.mode"] == group[1]
               and num(r["model.zeta"]) == zeta]
        cells = [group[1], f"{zeta:g}", f"{len(rs)} / {len(big)}"]
        for o in OBS:
            a, sa, _ = mean_se(r[o] for r in rs)
            b, sb, _ = mean_se(r[o] for r in big)
            cells += [pm(a, sa), pm(b, sb),
                      f"{b / a - 1:+.1%}" if big and math.isfinite(b) else ""]
        body.append(cells)
    heads = ["polarity", "zeta", "seeds: 32 / 48"]
    for o in ("rate", "D", "V", "V_a"):
        heads += [f"{o}: 32", f"{o}: 48", f"{o}: 48 against 32"]
    return table(heads, body)


def t_window_size_strong(_):
    """The rigid zeta = 0.06 line's alpha = 0 on windows of 48 (alpha_line_zeta0.06.csv)
    against 64 (alpha_line_zeta0.06_w64.csv), per seed and seeds averaged; a seed a
    guard stopped reads "stopped"."""
    big = read("alpha_line_zeta0.06_w64")
    if not big:
        return "(not run yet)\n"
    small = [r for r in read("alpha_line_zeta0.06") if num(r["model.alpha"]) == 0.0
             and r.get("model.polarity.mode", "shape") == "shape"]
    sizes = (("48", small), ("64", big))
    body = []
    for seed in sorted({int(r["seed"]) for r in small + big}):
        for w, rows in sizes:
            for r in (r for r in rows if int(r["seed"]) == seed):
                values = ([sig(num(r[o]), 4) for o in OBS] if r.get("status") != "failed"
                          else ["stopped"] + [""] * (len(OBS) - 1))
                body.append([f"seed {seed}", w, "1"] + values)
    for w, rows in sizes:
        done = ran(rows)
        body.append(["seeds averaged", w, str(len(done))]
                    + [pm(*mean_se(r[o] for r in done)[:2], digits=4) for o in OBS])
    return table(["run", "window", "seeds", "rate", "D", "V", "V_a"], body)


def t_box_check_strong(_):
    """The rigid zeta = 0.06, alpha = 0 point on the whole box (box_check_zeta0.06.toml)
    against windows of 48 and 64, each read over the same stretches of time
    (stretch_zeta0.06.csv, runs/stretch_rows.py; window 0 is the box), by window and
    step, and each one's difference from the box over that stretch."""
    return stretch_table([r for r in read("stretch_zeta0.06") if num(r["model.alpha"]) == 0.0])


def t_box_check_local_strong(_):
    """The local formulation's zeta = 0.06 point of the zeta line (alpha = 0.01, h = 0.5,
    dt = 0.25) on the whole box (zeta_line_local_strong_h05.toml) against windows of 64
    (zeta_line_local_strong_h05_w64.toml), read over the same stretches of time
    (stretch_local_zeta0.06.csv, runs/stretch_rows.py)."""
    return stretch_table(read("stretch_local_zeta0.06"))


def t_seeds_local_strong(_):
    """The local zeta line's strong end (zeta_line_local_strong_h05_w64.toml) seed by
    seed, with the step each ran at: the spread the seed means of the zeta_line table
    come from."""
    rows = read("zeta_line_local_strong_h05_w64")
    if not rows:
        return "(not run yet)\n"
    body = []
    for (_, z), rs in points(rows, "model.zeta").items():
        rs = sorted(rs, key=lambda r: int(r["seed"]))
        done = {id(r) for r in ran(rs)}
        line = [f"{z:g}", ", ".join(r["seed"] for r in rs),
                ", ".join(f"{num(r['time.dt']):g}" for r in rs)]
        line += [", ".join(sig(num(r[o]), 3) if id(r) in done else "failed"
                           for r in rs) for o in OBS]
        body.append(line)
    return table(["zeta", "seeds", "dt", "rate", "D", "V", "V_a"], body)


def t_step_local_strong(_):
    """The local zeta = 0.06 point's seed 3, run at dt = 0.0625, against its own state
    restarted at a larger step (validation/step_effect.py), both read over the same
    stretches (step_local_zeta0.06.csv, runs/stretch_rows.py), each step's difference
    from the smallest step's."""
    rows = read("step_local_zeta0.06")
    if not rows:
        return "(not run yet)\n"
    head = ["t", "dt", "seed"]
    for o in ("rate", "D", "V", "V_a"):
        head += [o, "against the smallest dt"]
    body = []
    # the whole stretch, then its halves
    for (t0, t1), span in by_stretch(rows, key=lambda s: (s[0], -s[1])):
        span = sorted(span, key=lambda r: -num(r["time.dt"]))
        ref = span[-1]
        for r in span:
            line = [f"{t0:g}-{t1:g}", r["time.dt"], r["seed"]]
            for o in OBS:
                line += [sig(num(r[o]), 4), "" if r is ref else
                         f"{100 * (num(r[o]) / num(ref[o]) - 1):+.1f} %"]
            body.append(line)
    return table(head, body)


def by_stretch(rows, key):
    """``[((t_min, t_max), rows)]``: ``rows`` (runs/stretch_rows.py's) grouped by the
    stretch of time each was read over, the stretches in the order of ``key``."""
    groups = defaultdict(list)
    for r in rows:
        groups[(num(r["t_min"]), num(r["t_max"]))].append(r)
    return sorted(groups.items(), key=lambda kv: key(kv[0]))


def stretch_table(stretch):
    """Runs read over common stretches of time (runs/stretch_rows.py's rows; window 0 is
    the box), by stretch, window and step, each with its difference from the box's mean
    over that stretch."""
    if not stretch:
        return "(not run yet)\n"
    head = ["t", "geometry", "runs"]
    for o in ("rate", "D", "V", "V_a"):
        head += [o, "against the box"]
    body = []
    for (t0, t1), rows in by_stretch(stretch, key=lambda s: s[1]):
        box = [r for r in rows if r["numerics.window"] == "0"]   # the box at its file's step
        ref = {o: mean_se(r[o] for r in box)[0] for o in OBS}
        kinds = sorted({(r["numerics.window"], r.get("time.dt", "")) for r in rows},
                       key=lambda k: (int(k[0]), -num(k[1] or "nan")))
        for w, dt in kinds:
            rs = [r for r in rows if (r["numerics.window"], r.get("time.dt", "")) == (w, dt)]
            line = [f"{t0:g}-{t1:g}", ("whole box" if w == "0" else f"windows of {w}")
                    + (f", dt = {dt}" if dt else ""), str(len(rs))]
            for o in OBS:
                m, se, _ = mean_se(r[o] for r in rs)
                line.append(pm(m, se, digits=4))
                line.append(f"{100 * (m / ref[o] - 1):+.1f} %" if w != "0" and
                            math.isfinite(ref[o]) and math.isfinite(m) else "")
            body.append(line)
    return table(head, body)


def restarts(name):
    """The rows of ``validation/results/NAME.csv`` (range_check.py, spike_check.py: a
    stopped run restarted at several steps) by ``(run, dt)``, in file order; ``None``
    when the file is missing."""
    p = ROOT / "validation" / "results" / f"{name}.csv"
    if not p.exists():
        return None
    with open(p, newline="") as fh:
        runs = defaultdict(list)
        for r in csv.DictReader(fh):
            runs[(r["run"], r["dt"])].append(r)
    return runs


def t_squeeze_local(_):
    """The local zeta = 0.06 point restarted after its relaxation with the guards off
    (validation/range_check.py; validation/results/squeeze_local_zeta0.06.csv): per
    geometry and step, the smallest cell area over the layer and when, the largest
    phi and leak fraction, and the smallest area of the last 100 time units (a cell
    that is lost stays near 0)."""
    runs = restarts("squeeze_local_zeta0.06")
    if runs is None:
        return "(not run yet)\n"
    body = []
    for (run, dt), rs in runs.items():
        t = [num(r["time"]) for r in rs]
        a = [num(r["area_min"]) for r in rs]
        k = min(range(len(a)), key=a.__getitem__)
        end = max(t)
        body.append([run, dt, f"{t[0]:g}-{end:g}", sig(a[k], 2), f"{t[k]:g}",
                     sig(min(x for x, tt in zip(a, t) if tt >= end - 100), 2),
                     sig(max(num(r["phi_max"]) for r in rs), 3),
                     sig(max(num(r["leak_max"]) for r in rs), 2)])
    return table(["run", "dt", "t", "smallest area / pi R^2", "at t",
                  "smallest area, last 100", "largest phi", "largest leak fraction"], body)


def t_alpha_step(_):
    """The rigid zeta = 0.06 alpha line's two ends on windows of 48 at dt = 0.5 and 0.25,
    over the same stretch t = 2000-3890 (stretch_zeta0.06.csv): whether the ends'
    difference (Figs. 4d, 5d) survives halving the step."""
    rows = [r for r in read("stretch_zeta0.06") if r["numerics.window"] == "48"
            and (num(r["t_min"]), num(r["t_max"])) == (2000.0, 3890.0)]
    if not rows:
        return "(not run yet)\n"
    body = []
    for dt in sorted({r["time.dt"] for r in rows}, key=num, reverse=True):
        ends = {a: [r for r in rows if r["time.dt"] == dt and num(r["model.alpha"]) == a]
                for a in (0.0, 0.1)}
        line = [dt, "/".join(str(len(ends[a])) for a in (0.0, 0.1))]
        for o in OBS[:3]:
            m0, se0, _ = mean_se(r[o] for r in ends[0.0])
            m1, se1, _ = mean_se(r[o] for r in ends[0.1])
            line += [pm(m0, se0, digits=4), pm(m1, se1, digits=4),
                     f"{100 * (m1 / m0 - 1):+.1f} %" if math.isfinite(m0) and math.isfinite(m1)
                     else ""]
        body.append(line)
    head = ["dt", "seeds (alpha 0 / 0.1)"]
    for o in ("rate", "D", "V"):
        head += [f"{o}: alpha 0", f"{o}: alpha 0.1", "change"]
    return table(head, body)


def t_spike_local(_):
    """The local zeta = 0.06 point's spike stop, restarted after its relaxation with the
    guards off at three steps (validation/spike_check.py;
    validation/results/spike_check.csv): per step, the largest one-step change of a
    cell's velocity over the median speed, when, which cell, the largest cell speed and
    the smallest area in those 10 time units."""
    runs = restarts("spike_check")
    if runs is None:
        return "(not run yet)\n"
    body = []
    for (run, dt), rs in runs.items():
        top = max(rs, key=lambda r: num(r["spike_max"]))
        body.append([run, dt, f"{num(rs[-1]['time']):g}", sig(num(top["spike_max"]), 3),
                     f"{num(top['time']) - 10:g}-{num(top['time']):g}",
                     top["cell_of_spike_max"], sig(num(top["speed_max"]), 3),
                     sig(num(top["speed_median"]), 2), sig(num(top["area_min"]), 2)])
    return table(["run", "dt", "to t", "largest spike (x median speed)", "in t",
                  "cell", "largest speed there", "median speed", "smallest area / pi R^2"],
                 body)


def t_fd_deformation(_):
    """``runs/fd_deformation.py``: D of the spectral solver and of the FD reference from
    the same layer, each at ``h``, at 10 time units and averaged over the run's second
    half, measured spectrally and by central differences."""
    rows = read("fd_deformation")
    if not rows:
        return "(not run yet)\n"
    groups = defaultdict(lambda: defaultdict(list))
    for r in rows:
        groups[(num(r["model.zeta"]), num(r["h"]))][r["solver"]].append(r)
    body = []
    for (zeta, h), by in sorted(groups.items()):
        if set(by) != {"spectral", "fd"}:
            continue
        T = max(num(r["time"]) for r in by["fd"])

        def at(solver, col, early):
            rs = by[solver]
            if early:
                return next(num(r[col]) for r in rs if num(r["time"]) == 10.0)
            return statistics.fmean(num(r[col]) for r in rs if num(r["time"]) >= T / 2)

        cells = [f"{zeta:g}", f"{h:g}", f"{T:g}", dt_str(by["fd"][0]["dt"])]
        for col in ("D_spectral", "D_central"):
            sp, fd = at("spectral", col, False), at("fd", col, False)
            cells += [f"{sp:.3f}", f"{fd:.3f}", f"{fd / sp:.2f}"]
        cells.append(f"{at('fd', 'D_spectral', True) / at('spectral', 'D_spectral', True):.2f}")
        cells.append(f"{num(by['fd'][0]['wall']):.0f}")
        body.append(cells)
    return table(["zeta", "h", "run", "FD dt", "D spectral solver", "D FD reference",
                  "FD / spectral", "D spectral solver (central)", "D FD (central)",
                  "FD / spectral (central)", "FD / spectral at t = 10", "FD wall s"], body)


def figure_fd_deformation(path):
    """D against time, both solvers, each zeta and h of runs/fd_deformation.py."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read("fd_deformation")
    if not rows:
        return None
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    keys = sorted({(num(r["model.zeta"]), num(r["h"])) for r in rows})
    for n, (zeta, h) in enumerate(keys):
        for solver, ls in (("spectral", "-"), ("fd", "--")):
            rs = [r for r in rows if num(r["model.zeta"]) == zeta and num(r["h"]) == h
                  and r["solver"] == solver]
            if rs:
                ax.plot([num(r["time"]) for r in rs], [num(r["D_spectral"]) for r in rs],
                        ls=ls, color=f"C{n}", label=f"{solver}, zeta {zeta:g}, h {h:g}")
    ax.set_xlabel("time after the relaxed layer")
    ax.set_ylabel("deformation D (spectral measure)")
    ax.set_title("58 cells, alpha = omega = 0.01, velocity rule", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def crossover(rows, x="model.zeta", threshold=0.15):
    """Where the seed-mean rate first crosses ``threshold`` along ``x``, interpolated
    linearly in ``log rate`` between the two points that bracket it (``nan`` where no
    pair does); a rate of 0 is taken as 1e-4, the figures' floor."""
    pts = sorted((xv, mean_se(r["rearrangement_rate"] for r in rs)[0])
                 for (_, xv), rs in points(rows, x, by=()).items())
    pts = [(xv, max(m, 1e-4)) for xv, m in pts if math.isfinite(m)]
    for (x0, r0), (x1, r1) in zip(pts, pts[1:]):
        if r0 < threshold <= r1:
            f = (math.log(threshold) - math.log(r0)) / (math.log(r1) - math.log(r0))
            return x0 + f * (x1 - x0)
    return math.nan


def ran(rows):
    """The rows of runs that finished (not stopped by a guard)."""
    return [r for r in rows if r.get("state") != "diverged"]


def read_all(names):
    return [r for name in names for r in read(name)]


# the local formulation's zeta line (shape rule) on 233 cells, and on 58
LOCAL_LINE = ("zeta_line_local", "zeta_line_local_w48", "zeta_line_local_strong",
              "zeta_line_local_strong_h05_w64")
# its velocity and Brownian rules (windows of 32 to zeta = 0.02, of 48 above)
LOCAL_RULES = ("zeta_line_local_rules", "zeta_line_local_rules_w48")
SMALL_LINE = ("size_local_58", "size_local_58_box")


def local_line():
    """The local formulation's zeta line (shape rule, 233 cells), runs that finished."""
    return ran(read_all(LOCAL_LINE))


def t_crossover(_):
    """The crossover in zeta of each line, at the paper's threshold (0.15 for 233 cells,
    scaled with the cell count) and at ten times it (the paper's rate read per sub-step
    of 0.1 time units)."""
    lines = [("cell", "shape", 233, ran(read("zeta_line"))),
             ("cell", "velocity", 233, [r for r in read("zeta_line_rules")
                                        if r["model.polarity.mode"] == "velocity"]),
             ("cell", "brownian", 233, [r for r in read("zeta_line_rules")
                                        if r["model.polarity.mode"] == "brownian"]),
             ("local", "shape", 233, local_line()),
             ("local", "velocity", 233, [r for r in ran(read_all(LOCAL_RULES))
                                         if r["model.polarity.mode"] == "velocity"]),
             ("local", "brownian", 233, [r for r in ran(read_all(LOCAL_RULES))
                                         if r["model.polarity.mode"] == "brownian"]),
             ("local", "shape, stabilised SBDF2 at dt = 2", 233,
              ran(read("zeta_line_local_s05"))),
             ("local", "shape, alpha = 0.0213 (a rigid cell's polar drive at 0.01)", 233,
              ran(read("zeta_line_local_polar"))),
             ("local", "shape", 58, ran(read_all(SMALL_LINE))),
             ("local", "shape", 800, ran(read("size_local_800"))),
             ("local", "shape, alpha = 0, omega = 0.005, J_pol = 0.1 (Fig. 2c)", 233,
              ran(read("fig2c_local_zeta")))]
    body = []
    for vel, mode, n, rows in lines:
        if not rows:
            continue
        zs = sorted({num(r["model.zeta"]) for r in rows})
        scale = n / PAPER_CELLS
        c1, c10 = (crossover(rows, threshold=t * scale) for t in THRESHOLDS)
        body.append([vel, mode, str(n), ", ".join(f"{z:g}" for z in zs),
                     "" if not math.isfinite(c1) else sig(c1, 3),
                     "" if not math.isfinite(c10) else sig(c10, 3)])
    return table(["velocity", "polarity", "cells", "zeta run", "crossover (rate 0.15)",
                  "crossover (rate 1.5: per sub-step of 0.1)"], body)


def size_table(small, cells):
    """``small`` (a line of ``cells`` cells) against 233 at the same zeta: the rate per
    cell (scaled to 233)."""
    if not small:
        return "(not run yet)\n"
    big = points(local_line(), "model.zeta", by=())
    body = []
    for (_, zeta), rs in points(small, "model.zeta", by=()).items():
        done = ran(rs)
        bs = big.get(((), zeta), [])
        line = [f"{zeta:g}", str(len(done)), str(len(bs))]
        m, se, _ = mean_se(num(r["rearrangement_rate"]) * PAPER_CELLS / cells for r in done)
        line += [pm(m, se), pm(*mean_se(r["rearrangement_rate"] for r in bs)[:2])]
        for o in OBS[1:]:
            line += [pm(*mean_se(r[o] for r in done)[:2]), pm(*mean_se(r[o] for r in bs)[:2])]
        body.append(line)
    head = ["zeta", f"seeds: {cells}", "seeds: 233", f"rate x 233/{cells}: {cells} cells",
            "rate: 233 cells"]
    for o in ("D", "V", "V_a"):
        head += [f"{o}: {cells}", f"{o}: 233"]
    return table(head, body)


def t_size(_):
    """58 cells against 233 (runs/sweeps/size_local_58*.toml)."""
    return size_table(read_all(SMALL_LINE), 58)


def t_size_800(_):
    """800 cells in 200 x 200 against 233 (runs/sweeps/size_local_800.toml)."""
    return size_table(read("size_local_800"), 800)


def t_size_3728(_):
    """3728 cells in 432 x 432 against 233 (runs/sweeps/size_local_3728.toml; sampled
    from t = 2000, the 233-cell line from 10000)."""
    return size_table(read("size_local_3728"), 3728)


def t_relax(_):
    rows = read("relax_local")
    if not rows:
        return "(not run yet)\n"
    line = [r for r in read("zeta_line_local") if num(r["model.zeta"]) == 0.015]
    body = []
    for relax, rs in [(num(r["cells.relax"]), [r]) for r in rows] + [(2000.0, line)]:
        if not rs:
            continue
        body.append([f"{relax:g}", str(len(rs))] + [pm(*mean_se(r[o] for r in rs)[:2])
                                                   for o in OBS])
    body.sort(key=lambda c: float(c[0]))
    return table(["relaxation", "seeds", "rate", "D", "V", "V_a"], body)


PAPER_FIG2C = {(0.0, 0.034): "Movie 1: liquid, near the unjamming boundary",
               (0.0, 0.02): "",
               (0.062, 0.0): "Movie 2: liquid, near the unjamming boundary",
               (0.02, 0.0): "Fig. 4a: jammed",
               (0.04, 0.0): ""}


def t_fig2c_axes(_):
    rows = read("fig2c_local_zeta") + read("fig2c_local_alpha")
    if not rows:
        return "(not run yet)\n"
    body = []
    for r in sorted(rows, key=lambda r: (num(r["model.alpha"]) if "model.alpha" in r else 0,
                                         num(r.get("model.zeta", 0)))):
        a = num(r.get("model.alpha", 0.0))
        z = num(r.get("model.zeta", 0.0))
        ok = r.get("state") != "diverged"
        body.append([f"{a:g}", f"{z:g}", PAPER_FIG2C.get((a, z), "")]
                    + [sig(r[o]) if ok else "" for o in OBS]
                    + [by_rate(num(r["rearrangement_rate"]), t) if ok else "stopped by a guard"
                       for t in THRESHOLDS])
    return table(["alpha", "zeta", "the paper", "rate", "D", "V", "V_a", "by the rate (0.15)",
                  "by the rate per sub-step (1.5)"], body)


# the 6 x 6 stability diagrams (runs/sweeps/fig2c_local*.toml, fig2d_local.toml); only
# the velocity rule's has a flocking state in the paper (Fig. 2d): the shape and
# Brownian layers are read by their rate (a jammed local layer's V_a can pass 0.15
# without a flock, "A jammed layer's V_a" in RESULTS.md)
DIAGRAMS = (("fig2c_local", "Fig. 2c, shape rule"),
            ("fig2c_local_brownian", "Fig. 2c's Brownian diagram"),
            ("fig2d_local", "Fig. 2d, velocity rule"))
FLOCKING_DIAGRAMS = ("fig2d_local",)


def diagram_state(r, flocking, threshold=THRESHOLDS[0]):
    """One run's state in a diagram: the sweep's label, or, without a flocking state,
    jammed or liquid by the rate (0.15 for 233 cells). At another rate ``threshold``
    a flocking run stays flocking and the others are read by that rate. A flock is
    named by section 3.4's two kinds, liquid-like (the rate at or above ``threshold``)
    or solid-like."""
    if r.get("state") == "diverged":
        return "diverged"
    if flocking and r.get("state") == "flocking":
        rate = num(r["rearrangement_rate"])
        return f"flocking, {'liquid' if rate >= threshold else 'solid'}-like"
    if flocking and threshold == THRESHOLDS[0]:
        return r.get("state", "")
    return by_rate(num(r["rearrangement_rate"]), threshold)


def diagram_states(rows, flocking=True, threshold=THRESHOLDS[0]):
    """``{(alpha, zeta): label}``: the state of each point by its seeds (the label all
    its finished seeds share, else their labels with counts; ``stopped`` for a point a
    guard stopped in every seed)."""
    out = {}
    by = defaultdict(list)
    for r in rows:
        by[(num(r["model.alpha"]), num(r["model.zeta"]))].append(
            diagram_state(r, flocking, threshold))
    for key, states in by.items():
        done = [x for x in states if x != "diverged"]
        if not done:
            out[key] = "stopped"
        elif len(set(done)) == 1:
            out[key] = done[0]
        else:
            out[key] = ", ".join(f"{x} {done.count(x)}" for x in sorted(set(done)))
    return out


def t_diagrams(_):
    """Each diagram's points that have run, zeta down the rows and alpha across, the
    state by the paper's thresholds for 233 cells (flocking only in Fig. 2d's)."""
    parts = []
    for name, title in DIAGRAMS:
        rows = read(name)
        if not rows:
            parts.append(f"{title} (`{name}.csv`): not run yet\n")
            continue
        states = diagram_states(rows, name in FLOCKING_DIAGRAMS)
        alphas = sorted({a for a, _ in states})
        zetas = sorted({z for _, z in states}, reverse=True)
        body = [[f"{z:g}"] + [states.get((a, z), "") for a in alphas] for z in zetas]
        parts.append(f"{title} (`{name}.csv`, {len(states)} of 36 points, "
                     f"{len(rows)} runs):\n\n"
                     + table(["zeta \\ alpha"] + [f"{a:g}" for a in alphas], body))
    return "\n".join(parts)


def figure_diagram(name, title, path):
    """A diagram's points as the paper draws them, a marker per state: by the paper's
    rate threshold (0.15 for 233 cells) and by ten times it (the paper's count read per
    sub-step of 0.1 time units, section "The zeta discrepancy")."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read(name)
    if not rows:
        return None
    style = {"jammed": ("s", "tab:blue"), "liquid": ("o", "tab:orange"),
             "flocking, liquid-like": ("^", "tab:red"),
             "flocking, solid-like": ("v", "tab:purple"), "stopped": ("X", "k")}
    # the whole grid of the sweep file, so that the figure fills in as points land
    from spectralcells import sweep as sweep_mod

    grid = sweep_mod.load(ROOT / "runs" / "sweeps" / f"{name}.toml").grid
    fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.8), sharey=True)
    for ax, threshold in zip(axes, THRESHOLDS):
        for (a, z), label in diagram_states(rows, name in FLOCKING_DIAGRAMS,
                                            threshold).items():
            marker, colour = style.get(label, ("D", "0.5"))   # mixed seeds: grey diamonds
            ax.scatter([a], [z], marker=marker, color=colour, s=70)
        for lim, key in ((ax.set_xlim, "model.alpha"), (ax.set_ylim, "model.zeta")):
            lo, hi = min(grid[key]), max(grid[key])
            lim(lo - 0.06 * (hi - lo), hi + 0.06 * (hi - lo))
        ax.set_xlabel("alpha")
        which = " (the paper's)" if threshold == THRESHOLDS[0] else " (per sub-step of 0.1)"
        ax.set_title(f"rate threshold {threshold:g}{which}", fontsize=9)
    axes[0].set_ylabel("zeta")
    for label, (marker, colour) in list(style.items()) + [("seeds differ", ("D", "0.5"))]:
        axes[1].scatter([], [], marker=marker, color=colour, label=label)
    fig.suptitle(f"{title}, local formulation, 233 cells", fontsize=9)
    axes[1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


# ---- figure by figure: the paper's statements against the full-size runs ----------

def where(rows, **match):
    """The finished rows whose columns equal ``match`` (``model_zeta`` for
    ``model.zeta``; numbers compared as numbers, text as text)."""
    def eq(r, k, v):
        got = r.get(k.replace("_", ".", 1) if k.startswith("model_") else k, "")
        return got == v if isinstance(v, str) else num(got) == v
    return [r for r in ran(rows) if all(eq(r, k, v) for k, v in match.items())]


def mean(rows, o):
    return mean_se(r[o] for r in rows)[0]


def rule_rows(rows, mode):
    return [r for r in ran(rows) if r.get("model.polarity.mode", "shape") == mode]


def line(rows, x, o):
    """``[(x, seed mean of o)]`` along ``x``, finished runs."""
    return [(xv, mean(rs, o)) for (_, xv), rs in points(ran(rows), x, by=()).items()]


def steepest(pts, log=False):
    """The interval ``(x0, x1)`` of ``pts`` where ``o`` (or ``log o``) rises fastest."""
    f = (lambda y: math.log(max(y, 1e-12))) if log else (lambda y: y)
    best = max(zip(pts, pts[1:]), key=lambda ab: (f(ab[1][1]) - f(ab[0][1]))
               / (ab[1][0] - ab[0][0]), default=None)
    return None if best is None else (best[0][0], best[1][0])


def yes(ok):
    return " **agrees**" if ok else " **disagrees**"


def fmt_cross(rows, scale=1.0):
    """The crossover at both thresholds, and whether either is the paper's 0.025
    (within 25 %)."""
    if not rows:
        return ""
    out = []
    for t in THRESHOLDS:
        c = crossover(rows, threshold=t * scale)
        out.append(f"{sig(c, 2)} (rate {t:g})" + yes(abs(c / 0.025 - 1) < 0.25)
                   if math.isfinite(c) else f"none in range (rate {t:g})")
    return "; ".join(out)


def rigid_zeta(mode="shape"):
    return ran(read("zeta_line")) if mode == "shape" else rule_rows(read("zeta_line_rules"), mode)


def local_zeta(mode="shape"):
    return local_line() if mode == "shape" else rule_rows(read_all(LOCAL_RULES), mode)


def both(text):
    """An evidence function applying ``text(zeta line of one formulation)`` to each."""
    return lambda: (text(rigid_zeta), text(local_zeta))


def c_crossover(get):
    return fmt_cross(get())


def c_rules(get):
    """The rules' crossovers at the paper's threshold and at ten times it (as the
    crossover row reads both), and their spread."""
    out = []
    for t in THRESHOLDS:
        got = {m: crossover(get(m), threshold=t) for m in ("shape", "velocity", "brownian")
               if get(m)}
        got = {m: c for m, c in got.items() if math.isfinite(c)}
        if not got:
            continue
        head = f"crossover (rate {t:g}): " + ", ".join(f"{m} {sig(c, 2)}"
                                                       for m, c in got.items())
        if len(got) < 2:
            out.append(head + "; one rule only")
            continue
        spread = max(got.values()) / min(got.values()) - 1
        out.append(head + f"; spread {100 * spread:.0f} %" + yes(spread < 0.25))
    return "; ".join(out)


def c_d_steepest(get):
    iv = steepest(line(get(), "model.zeta", "deformation"))
    return "" if iv is None else (f"steepest between zeta = {iv[0]:g} and {iv[1]:g}"
                                  + yes(iv[0] - 0.005 <= 0.025 <= iv[1] + 0.005))


def c_v_zeta(get):
    rows = get()
    iv = steepest(line(rows, "model.zeta", "speed"), log=True)
    c = crossover(rows)
    return "" if iv is None else (f"log V steepest between zeta = {iv[0]:g} and {iv[1]:g}; "
                                  f"this formulation's crossover {sig(c, 2)}"
                                  + yes(iv[0] - 0.005 <= c <= iv[1] + 0.005))


def fig2c_rows(vel):
    """The runs at Fig. 2c's parameters (omega = 0.005, shape rule): Fig. 4a, b's windows
    and, in the local formulation, the axes' full-protocol runs."""
    rows = [r for r in read("fig4ab") if r["model.velocity"] == vel]
    if vel == "local":
        rows += [dict(r, **{"model.alpha": "0"}) for r in read("fig2c_local_zeta")]
        rows += [dict(r, **{"model.zeta": "0"}) for r in read("fig2c_local_alpha")]
    return rows


def agreeing_thresholds(rate, paper):
    """The thresholds at which a rate gives the paper's state: ``"jammed"``,
    ``"liquid"``, or ``"border"`` (liquid within a factor of three of the threshold);
    none for no rate."""
    good = []
    for t in THRESHOLDS:
        got = by_rate(rate, t)
        if got == paper or (paper == "border" and got == "liquid" and rate < 3 * t):
            good.append(f"{t:g}")
    return good


def agrees_at(good):
    return f" **agrees** at {' and '.join(good)}" if good else " **disagrees**"


def c_point(a, z, paper):
    """The state of the run at (alpha, zeta) by both thresholds; agrees if the paper's
    state (:func:`agreeing_thresholds`) holds at either."""
    def text(vel):
        rs = where(fig2c_rows(vel), model_alpha=a, model_zeta=z)
        if not rs:
            return ""
        r = mean(rs, "rearrangement_rate")
        states = [f"{by_rate(r, t) or 'no rate'} by {t:g}" for t in THRESHOLDS]
        return f"rate {sig(r)}: " + ", ".join(states) + agrees_at(agreeing_thresholds(r, paper))
    return lambda: (text("cell"), text("local"))


def movie_row(name, vel):
    """The row of runs/results/movies.csv (runs/movies.py) of movie ``name`` run in the
    formulation ``vel`` (the run ``<name>_<vel>``), or ``None``."""
    rs = [r for r in read("movies") if r["run"] == f"{name}_{vel}"]
    return rs[0] if rs else None


def movie_text(r, paper):
    """A movie run against the paper's ``paper`` state (``"border"``, ``"liquid"`` or
    ``"flocking"``), its rate read per 233 cells at both thresholds."""
    n = int(r["cells"])
    rate = num(r["rearrangement_rate"]) * PAPER_CELLS / n
    head = (f"the movie ({n} cells, t = {r['t_min']}-{r['t_max']}): rate {sig(rate)} per "
            f"{PAPER_CELLS} cells, V_a {sig(num(r['vicsek']), 2)}, {r['state']}"
            + (f", {r['flock']}" if r["flock"] else ""))
    if paper == "flocking":
        return head + yes(r["state"] == "flocking")
    # a flocking layer is not the liquid the paper names, whatever its rate
    return head + agrees_at(agreeing_thresholds(rate, paper) if r["state"] == "liquid" else [])


def c_movie(name, paper, a=None, z=None):
    """A supplementary movie's claim from its own run at the stated size, where it has
    run, after the 233-cell point at the same (alpha, zeta) where that has."""
    point = c_point(a, z, paper) if a is not None else (lambda: ("", ""))

    def f():
        out = []
        for vel, at233 in zip(("cell", "local"), point()):
            r = movie_row(name, vel)
            parts = [t for t in ((f"233 cells: {at233}" if at233 and r else at233),
                                 movie_text(r, paper) if r else "") if t]
            out.append("; ".join(parts) or "not run")
        return tuple(out)
    return f


def c_movie_extension():
    """Movies 1 and 3: D from zeta = 0.034 to 0.044 at alpha = 0; a "clear increase"
    is one of 10 % or more."""
    out = []
    for vel in ("cell", "local"):
        a, b = movie_row("movie1", vel), movie_row("movie3", vel)
        if not (a and b):
            out.append("not run" if not (a or b) else
                       f"Movie {'3' if a else '1'} not run")
            continue
        d1, d3 = num(a["deformation"]), num(b["deformation"])
        out.append(f"D {sig(d1)} at 0.034, {sig(d3)} at 0.044 ({100 * (d3 / d1 - 1):+.0f} %)"
                   + yes(d3 >= 1.1 * d1))
    return tuple(out)


def t_movies(_):
    rows = read("movies")
    if not rows:
        return "(not run yet)\n"
    body = [[r["run"], r["model.velocity"], r["model.polarity.mode"], r["model.alpha"],
             r["model.zeta"], r["cells"], f"{r['box']} x {r['box']}",
             f"{num(r['time.dt']):g}", f"{num(r['numerics.window']):g}",
             f"{r['t_min']}-{r['t_max']}", sig(num(r["rearrangement_rate"])),
             sig(num(r["rearrangement_rate"]) * PAPER_CELLS / int(r["cells"])),
             sig(num(r["deformation"])), sig(num(r["speed"])), sig(num(r["vicsek"])),
             r["state"], r["flock"]] for r in rows]
    return table(["run", "formulation", "polarity", "alpha", "zeta", "cells", "box", "dt",
                  "window", "t", "rate", f"rate per {PAPER_CELLS} cells", "D", "V", "V_a",
                  "state", "flock"], body)


def alpha_rows(vel=None):
    """The alpha line's runs at zeta = 0.005, of one formulation (``vel``) or both."""
    return [r for r in read_all(ALPHA_SWEEPS) if vel in (None, r.get("model.velocity"))]


def alpha_evidence(text):
    """``text`` of the shape rule's alpha line at zeta = 0.005 in each formulation; in the
    local one, where that line has not run, of Fig. 2c's alpha axis (zeta = 0, omega =
    0.005)."""
    def f():
        rigid = rule_rows(alpha_rows("cell"), "shape")
        local = rule_rows(alpha_rows("local"), "shape")
        axis = read("fig2c_local_alpha")
        return (text(rigid) if rigid else "",
                text(local) if local else
                (text(axis) + " (zeta = 0, omega = 0.005)") if axis else "")
    return f


def d_alpha(rows):
    pts = line(rows, "model.alpha", "deformation")
    rise = len(pts) > 1 and all(b[1] > a[1] for a, b in zip(pts, pts[1:]))
    return ", ".join(f"D {sig(d)} at alpha = {a:g}" for a, d in pts) + yes(rise)


def v_alpha(rows):
    pts = [(a, v / a) for a, v in line(rows, "model.alpha", "speed") if a]
    lin = len(pts) > 1 and max(p[1] for p in pts) / min(p[1] for p in pts) < 1.25
    return ", ".join(f"V/alpha {sig(q, 2)} at {a:g}" for a, q in pts) + yes(lin)


def c_flocking():
    def text(rows):
        rows = ran(rows)
        if not rows:
            return ""
        modes = ("velocity", "shape", "brownian")
        by_alpha = defaultdict(set)
        for r in rows:
            by_alpha[num(r["model.alpha"])].add(r["model.polarity.mode"])
        every = [a for a, ms in by_alpha.items() if ms >= set(modes)]
        top = max(every) if every else max(by_alpha)   # the largest alpha every rule ran
        va = {m: mean([r for r in rows if r["model.polarity.mode"] == m
                       and num(r["model.alpha"]) == top], "vicsek") for m in modes}
        va = {m: v for m, v in va.items() if math.isfinite(v)}
        ok = (va.get("velocity", 0) > 0.15
              and all(v < 0.15 for m, v in va.items() if m != "velocity"))
        return (f"V_a at alpha = {top:g}: " + ", ".join(f"{m} {sig(v, 2)}" for m, v in va.items())
                + (yes(ok) if len(va) == 3 else "; not every rule yet"))
    return text(alpha_rows("cell")), text(alpha_rows("local"))


def c_flock_kinds():
    """The velocity rule's flocks along alpha: liquid-like (rate above 0.15) or
    solid-like; agrees when both occur, the liquid-like at the smaller alpha."""
    def text(rows):
        pts = [(a, mean(rs, "vicsek"), mean(rs, "rearrangement_rate"))
               for (_, a), rs in points(rule_rows(rows, "velocity"), "model.alpha",
                                        by=()).items()]
        from spectralcells.analysis import flock_kind

        flocks = [(a, va, r) for a, va, r in pts if flock_kind(r, va)]
        if not flocks:
            return ""
        kinds = [flock_kind(r, va) for _, va, r in flocks]
        ok = ("liquid-like" in kinds and "solid-like" in kinds
              and max(a for (a, _, _), k in zip(flocks, kinds) if k == "liquid-like")
              < min(a for (a, _, _), k in zip(flocks, kinds) if k == "solid-like"))
        return ("; ".join(f"alpha = {a:g}: V_a {sig(va, 2)}, rate {sig(r, 2)}, {k}"
                          for (a, va, r), k in zip(flocks, kinds)) + yes(ok))
    return text(alpha_rows("cell")), text(alpha_rows("local"))


def diagram_flock_rows(name="fig2d_local"):
    """``{zeta: [(alpha, state), ...]}`` of a flocking diagram's points with a polar force
    (``alpha > 0``), alpha ascending: its rows as :func:`diagram_states` labels them."""
    rows = read(name)
    out = defaultdict(list)
    for (a, z), st in sorted(diagram_states(rows, True).items()):
        if a > 0:
            out[z].append((a, st))
    return dict(out)


KIND_LETTER = {"flocking, liquid-like": "L", "flocking, solid-like": "S"}


def c_diagram_flock_kinds():
    """Fig. 2d's rows: along each, the flocks' kinds by alpha (L liquid-like, S
    solid-like, - no flock). Agrees when some row has a liquid-like flock at a smaller
    alpha than a solid-like one, and no row the other way round."""
    rows = diagram_flock_rows()
    if not rows:
        return "", ""
    seqs = {z: "".join(KIND_LETTER.get(st, "-") for _, st in pts) for z, pts in rows.items()}
    order = {z: q.replace("-", "") for z, q in seqs.items()}
    both_ways = [z for z, q in order.items() if "LS" in q]   # liquid-like, then solid-like
    reversed_ = [z for z, q in order.items() if "SL" in q]
    alphas = sorted({a for pts in rows.values() for a, _ in pts})
    text = (f"the diagram's rows along alpha = {', '.join(f'{a:g}' for a in alphas)} (L "
            "liquid-like, S solid-like flock, - none): "
            + "; ".join(f"zeta {z:g}: {' '.join(seqs[z])}" for z in sorted(seqs))
            + (f"; liquid-like then solid-like at zeta = {', '.join(f'{z:g}' for z in both_ways)}"
               if both_ways else "")
            + yes(both_ways and not reversed_))
    return "", text


def c_diagram_flock_destroyed():
    """Fig. 2d: the weakest polar force that flocks, row by row. Agrees when it never
    falls as zeta grows and is larger at the largest zeta than at zeta = 0."""
    rows = diagram_flock_rows()
    weakest = {z: min((a for a, st in pts if st.startswith("flocking")), default=None)
               for z, pts in rows.items()}
    zs = sorted(z for z, a in weakest.items() if a is not None)
    if len(zs) < 2:
        return "", ""
    w = [weakest[z] for z in zs]
    ok = all(b >= a for a, b in zip(w, w[1:])) and w[-1] > w[0]
    return "", ("the weakest alpha that flocks: "
                + ", ".join(f"{weakest[z]:g} at zeta = {z:g}" for z in zs) + yes(ok))


def c_brownian_like_shape():
    """Fig. 2c's caption: the Brownian diagram against the shape one, point by point, by
    the rate at the paper's threshold, over the points with a polar force that both have
    (the ``alpha = 0`` column is one set of runs). Agrees when at least nine in ten
    points share their state."""
    shape = diagram_states(read("fig2c_local"), False)
    brownian = diagram_states(read("fig2c_local_brownian"), False)
    # a point a guard stopped has no state to compare (it reruns with --retry-failed)
    common = sorted(k for k in brownian if k in shape and k[0] > 0
                    and "stopped" not in (shape[k], brownian[k]))
    if not common:
        return "", ""
    differ = [k for k in common if shape[k] != brownian[k]]
    same = len(common) - len(differ)
    driven = sum(1 for k in shape if k[0] > 0)   # the shape diagram's points to compare
    text = (f"{same} of {len(common)} points with a polar force in the "
            "same state"
            + (" (" + "; ".join(f"alpha = {a:g}, zeta = {z:g}: shape {shape[(a, z)]}, "
                                f"Brownian {brownian[(a, z)]}" for a, z in differ) + ")"
               if differ else "")
            + (f"; {len(common)} of the {driven} run so far" if len(common) < driven else "")
            + yes(same >= 0.9 * len(common)))
    return "", text


def t_brownian_shape(_):
    """Fig. 2c's Brownian diagram against the shape one, point by point where both have
    finished (the ``alpha = 0`` column, one set of runs for both, left out): the rates,
    and the Brownian layer's rate, deformation and speed over the shape layer's (seed
    means); the last row the median of each ratio."""
    def means(name):
        by = defaultdict(list)
        for r in ran(read(name)):
            if num(r["model.alpha"]) > 0:
                by[(num(r["model.zeta"]), num(r["model.alpha"]))].append(r)
        return {k: {o: mean_se(r[o] for r in rs)[0] for o in OBS} for k, rs in by.items()}

    shape, brownian = means("fig2c_local"), means("fig2c_local_brownian")
    common = sorted(k for k in brownian if k in shape)
    if not common:
        return "(not run yet)\n"
    ratios = {o: [brownian[k][o] / shape[k][o] for k in common]
              for o in ("rearrangement_rate", "deformation", "speed")}
    out = [[f"{z:g}", f"{a:g}", sig(shape[(z, a)]["rearrangement_rate"]),
            sig(brownian[(z, a)]["rearrangement_rate"])]
           + [f"{ratios[o][i]:.2f}" for o in ratios]
           for i, (z, a) in enumerate(common)]
    out.append(["median", "", "", ""] + [f"{statistics.median(v):.2f}" for v in ratios.values()])
    return table(["zeta", "alpha", "rate, shape", "rate, Brownian", "rate, Brownian / shape",
                  "D, Brownian / shape", "V, Brownian / shape"], out)


def t_rules_seeds(_):
    """Seeds 2 and 3 of both rules where the Brownian diagram's layer rearranged most
    slowly against the shape one (fig2c_local_rules_seeds.csv, ``zeta = 0``), beside seed
    1 (the diagrams' rows): per seed the two rates and the Brownian layer's rate, ``D``
    and ``V`` over the shape layer's of the same seed (the same relaxed layer), then per
    ``alpha`` the rates' seed means and the mean of each ratio over the seeds, ± their
    standard errors, and the ratio's distance from 1 in standard errors."""
    extra = ran(read("fig2c_local_rules_seeds"))
    alphas = sorted({num(r["model.alpha"]) for r in extra})
    if not alphas:
        return "(not run yet)\n"
    def point(r):
        return num(r["model.alpha"]), int(num(r["seed"]))

    runs = defaultdict(dict)   # (alpha, seed) -> {rule: row}
    for name, rule in (("fig2c_local", "shape"), ("fig2c_local_brownian", "brownian")):
        for r in ran(read(name)):
            if num(r["model.zeta"]) == 0 and num(r["model.alpha"]) in alphas:
                runs[point(r)][rule] = r
    for r in extra:
        runs[point(r)][r["model.polarity.mode"]] = r
    ratio_of = {"rearrangement_rate": "rate", "deformation": "D", "speed": "V"}
    out = []
    for a in alphas:
        pairs = [(s, rs) for (aa, s), rs in sorted(runs.items())
                 if aa == a and len(rs) == 2]
        ratios = {o: [num(rs["brownian"][o]) / num(rs["shape"][o]) for _, rs in pairs]
                  for o in ratio_of}
        for i, (s, rs) in enumerate(pairs):
            out.append([f"{a:g}", str(s), sig(num(rs["shape"]["rearrangement_rate"])),
                        sig(num(rs["brownian"]["rearrangement_rate"]))]
                       + [f"{ratios[o][i]:.2f}" for o in ratio_of] + [""])
        if len(pairs) > 1:
            rate = {rule: mean_se(rs[rule]["rearrangement_rate"] for _, rs in pairs)
                    for rule in ("shape", "brownian")}
            summary = {o: mean_se(v) for o, v in ratios.items()}
            m, se, _ = summary["rearrangement_rate"]
            out.append([f"{a:g}", f"mean of {len(pairs)}", pm(*rate["shape"][:2]),
                        pm(*rate["brownian"][:2])]
                       + [f"{summary[o][0]:.2f} ± {summary[o][1]:.2f}" for o in ratio_of]
                       + [f"{(m - 1) / se:+.1f}" if se > 0 else ""])
    return table(["alpha", "seed", "rate, shape", "rate, Brownian"]
                 + [f"{v}, Brownian / shape" for v in ratio_of.values()]
                 + ["rate ratio - 1, in standard errors"], out)


def c_flock_zeta(get):
    pts = line(get("velocity"), "model.zeta", "vicsek")
    if not pts:
        return ""
    ok = pts[0][1] > 0.15 and pts[-1][1] < 0.15
    return "velocity rule V_a: " + ", ".join(f"{sig(v, 2)} at {z:g}" for z, v in pts) + yes(ok)


def c_jammed_vicsek(get):
    rs = [r for r in get() if num(r["model.zeta"]) == 0.0]
    if not rs:
        return ""
    va = mean(rs, "vicsek")
    return f"V_a {sig(va, 2)} at rate {sig(mean(rs, 'rearrangement_rate'), 2)}" + yes(va < 0.15)


def strong_evidence(sweeps, text):
    """``text`` of the shape rule's finished runs on a zeta = 0.06 line (``sweeps``) in
    each formulation; where a guard stopped every one of them, how many there were."""
    def f():
        out, lines = [], read_all(sweeps)
        for vel, none in (("cell", "not run at full size"), ("local", local_strong())):
            tried = [r for r in lines if r.get("model.velocity") == vel
                     and r.get("model.polarity.mode", "shape") == "shape"]
            rows = ran(tried)
            out.append(text(rows) if rows else
                       f"{len(tried)} runs, each stopped by a guard (section \"The "
                       "`zeta = 0.06` lines\")" if tried else none)
        return tuple(out)
    return f


def steps(rows, x, o):
    """Each step along ``x`` of the seed mean of ``o``: ``(x, mean, change)`` with
    ``change`` +1 for a rise, -1 for a fall, 0 where the two points differ by less than
    twice their combined standard error, None where either has one seed (no error to
    tell a change from the seeds' spread); the first point's change is None."""
    pts = [(xv, *mean_se(r[o] for r in rs)) for (_, xv), rs in
           points(ran(rows), x, by=()).items()]
    out = []
    for k, (xv, m, se, n) in enumerate(pts):
        change = None
        if k and n > 1 and pts[k - 1][3] > 1:
            d, err = m - pts[k - 1][1], math.hypot(se, pts[k - 1][2])
            change = 0 if abs(d) < 2 * err else (1 if d > 0 else -1)
        out.append((xv, m, change))
    return out


def resolved(changes, want):
    """The reading of a line's steps (:func:`steps`) against the ``want`` of each:
    agrees, disagrees, or, where a step has one seed, not resolved (the means alone
    are quoted; a difference within the seeds' spread reads as no change)."""
    if any(c is None for c in changes):
        return " (one seed at a point) **not resolved**"
    return yes(all(c == want for c in changes))


def seeds_text(rows, x):
    n = [len(rs) for rs in points(ran(rows), x, by=()).values()]
    return f"; seeds {'/'.join(map(str, n))}"


def rate_alpha_smooth(rows):
    """Fig. 4d: the rate rises with alpha at every step, beyond the seeds' spread, and
    never crosses the threshold (no jammed-liquid crossover along the line, as there is
    along zeta in Fig. 4c)."""
    pts = steps(rows, "model.alpha", "rearrangement_rate")
    values = ", ".join(f"rate {sig(v)} at alpha = {a:g}" for a, v, _ in pts)
    if len(pts) < 2:
        return values
    changes = [c for _, _, c in pts[1:]]
    word = {1: "yes", 0: "within the seeds' spread", -1: "no", None: "one seed"}
    liquid = all(v >= THRESHOLDS[0] for _, v, _ in pts)
    reading = resolved(changes, 1) if liquid else yes(False)
    whole = pts[-1][1] / pts[0][1] - 1
    return (values + f" ({whole:+.1%} over the line)" + seeds_text(rows, "model.alpha")
            + "; rises at every step: " + ", ".join(word[c] for c in changes)
            + f"; liquid throughout: {'yes' if liquid else 'no'}" + reading)


def d_omega_rises(rows):
    """Fig. 5b: D rises with omega at every step, beyond the seeds' spread."""
    pts = steps(rows, "model.omega", "deformation")
    return (", ".join(f"D {sig(d)} at omega = {o:g}" for o, d, _ in pts)
            + (seeds_text(rows, "model.omega") + resolved([c for _, _, c in pts[1:]], 1)
               if len(pts) > 1 else ""))


def d_alpha_falls(rows):
    """Fig. 5d: D at the largest alpha below D at alpha = 0, beyond the seeds' spread."""
    pts = steps(rows, "model.alpha", "deformation")
    values = ", ".join(f"D {sig(d)} at alpha = {a:g}" for a, d, _ in pts)
    if len(pts) < 2:
        return values
    # the two ends alone, as one step
    ends = steps([r for r in ran(rows) if num(r["model.alpha"]) in (pts[0][0], pts[-1][0])],
                 "model.alpha", "deformation")
    return values + seeds_text(rows, "model.alpha") + resolved([ends[-1][2]], -1)


OTHER_RULES = ("velocity", "brownian")


def with_shared_start(rows):
    """The finished runs of ``rows``, with the shape rule's runs at alpha = 0 copied in
    as the first point of each other polarity rule that has runs of the same
    formulation: without a polar force the polarity does not act on the cells, so the
    rules' alpha = 0 runs would be the same runs (``terms.py`` builds no polar term at
    alpha = 0)."""
    done = ran(rows)
    out = list(done)
    for vel in sorted({r.get("model.velocity", "") for r in done}):
        mine = [r for r in done if r.get("model.velocity", "") == vel]
        start = [r for r in mine if r.get("model.polarity.mode", "shape") == "shape"
                 and num(r["model.alpha"]) == 0.0]
        for mode in OTHER_RULES:
            if start and any(r.get("model.polarity.mode") == mode for r in mine):
                out += [{**r, "model.polarity.mode": mode} for r in start]
    return out


def with_other_rules(sweeps, text):
    """:func:`strong_evidence` (``text`` of the shape rule's runs in each formulation)
    followed by ``text`` of each other polarity rule's runs on ``sweeps``, from the
    shape rule's alpha = 0 (:func:`with_shared_start`)."""
    evidence = strong_evidence(sweeps, text)

    def f():
        out, lines = [], with_shared_start(read_all(sweeps))
        for vel, shape_text in zip(("cell", "local"), evidence()):
            mine = [r for r in lines if r.get("model.velocity") == vel]
            extra = []
            for mode in OTHER_RULES:
                rs = [r for r in mine if r.get("model.polarity.mode") == mode]
                if any(num(r["model.alpha"]) != 0.0 for r in rs):
                    extra.append(f"{mode} rule (alpha = 0: the shape rule's runs): " + text(rs))
            out.append("; ".join(([f"shape rule: {shape_text}"] if extra else
                                  [shape_text] if shape_text else []) + extra))
        return tuple(out)
    return f


FIG3_FIELDS = {"com": "centre-of-mass", "pointwise": "pointwise (eq. 2)",
               "voronoi": "centre-of-mass, Voronoi cells"}


def fig3_runs(cells=None):
    """``{(run, field): rows}`` of runs/results/fig3_correlations.csv (runs/fig3.py;
    ``field``: the velocity coarse-grained, the cells' centre-of-mass velocities on the
    ``phi`` frames or on Voronoi cells, or eq. 2's pointwise one); ``cells``: only the
    runs of that many cells (800: the movies, 233: the diagrams' runs)."""
    out = defaultdict(list)
    for r in read("fig3_correlations"):
        if cells is None or int(r["cells"]) == cells:
            out[(r["run"], r.get("field") or "com")].append(r)
    return dict(out)


def fig3_lines():
    """Fig. 3c-f's two families of the 233-cell runs (Voronoi fields): ``{"zeta": [(zeta,
    rows)], "alpha": [(alpha, rows)]}``, at ``alpha = 0`` by ``zeta`` (panels c, d) and
    at ``zeta = 0`` by ``alpha`` (e, f); the passive run ``alpha = zeta = 0`` is in
    both."""
    runs = [rows for (run, field), rows in fig3_runs(PAPER_CELLS).items()
            if field == "voronoi" and run.split("/")[0] not in FIG3_LINES]
    fam = {"zeta": [], "alpha": []}
    for rows in runs:
        a, z = num(rows[0]["model.alpha"]), num(rows[0]["model.zeta"])
        if a == 0:
            fam["zeta"].append((z, rows))
        if z == 0:
            fam["alpha"].append((a, rows))
    return {k: sorted(v, key=lambda p: p[0]) for k, v in fam.items()}


def sweep_row(run):
    """The results-table row of a sweep's run named ``<sweep>/<stem>`` (runs/fig3.py),
    matched on the keys its stem names (``seed=1_zeta=0_alpha=0.02``; each the column
    whose last part it is, ``mode``: ``model.polarity.mode``)."""
    from spectralcells.sweep import same_value

    sweep, stem = run.split("/")
    keys = dict(part.split("=") for part in stem.split("_") if "=" in part)
    for r in read(sweep):
        cols = {k: next((c for c in r if c == k or c.endswith("." + k)), None) for k in keys}
        if all(c is not None and same_value(r[c], v) for c, v in zip(cols.values(), keys.values())):
            return r
    return None


#: the lines whose runs runs/fig3.py has read (Voronoi fields, shape rule): sweep ->
#: (formulation, the key the line varies)
FIG3_LINES = {"zeta_line": ("cell", "model.zeta"), "zeta_line_local": ("local", "model.zeta"),
              "zeta_line_local_strong_h05_w64": ("local", "model.zeta"),
              "alpha_line_zeta0.005": ("cell", "model.alpha"),
              "alpha_line_local_zeta0.005": ("local", "model.alpha")}


def fig3_line_runs(sweeps=None):
    """``{(formulation, key, value): [rows of each seed's run]}`` of :data:`FIG3_LINES`
    (``sweeps``: only these)."""
    groups = defaultdict(list)
    for (run, field), rows in fig3_runs(PAPER_CELLS).items():
        sweep = run.split("/")[0]
        if field == "voronoi" and sweep in FIG3_LINES and (sweeps is None or sweep in sweeps):
            vel, key = FIG3_LINES[sweep]
            groups[(vel, key, num(rows[0][key]))].append(rows)
    return dict(sorted(groups.items()))


def t_fig3_zeta_lines(_):
    """Fig. 3's lengths on the zeta line (alpha = omega = 0.01) and the alpha line
    (zeta = 0.005, omega = 0.01) of each formulation, shape rule, mean ± standard error
    over seeds."""
    groups = fig3_line_runs()
    if not groups:
        return "(not run yet)\n"
    body = []
    for (vel, key, x), runs in groups.items():
        rates = [num((sweep_row(rows[0]["run"]) or {}).get("rearrangement_rate", "nan"))
                 for rows in runs]
        rate = mean_se(rates)[0]
        line = "zeta (alpha = 0.01)" if key == "model.zeta" else "alpha (zeta = 0.005)"
        stretch = ", ".join(sorted({f"{r[0]['t_min']}-{r[0]['t_max']}" for r in runs}))
        h = ", ".join(sorted({f"{set_value(r[0]['run'].split('/')[0], 'domain.spacing') or 1:g}"
                              for r in runs}))
        cells = [vel, line, f"{x:g}", str(len(runs)), stretch, h, sig(rate, 3), by_rate(rate)]
        for col, level in (("C_vv_less_mean", 0.0), ("C_vv_less_mean", 0.1), ("C_ww", 0.0)):
            cells.append(pm(*mean_se(zero_crossing(rows, col, level) for rows in runs)[:2]))
        body.append(cells)
    return table(["formulation", "line", "value", "seeds", "t", "h", "rate", "by the rate",
                  "C_vv less the mean: first zero (diameters)", "C_vv less the mean at 0.1",
                  "C_ww first zero"], body)


def zero_crossing(rows, col, level=0.0):
    """The first ``r`` (in cell diameters) where ``col`` reaches ``level`` (0: its first
    zero), interpolated."""
    from spectralcells.analysis import correlation_length

    return correlation_length([num(r["r_diameters"]) for r in rows],
                              [num(r[col]) for r in rows], level)


def c_fig3():
    def text(vel):
        parts, ok = [], []
        for (name, field), rows in fig3_runs(800).items():
            if rows[0]["model.velocity"] != vel or field == "voronoi":
                continue
            lv, lw = zero_crossing(rows, "C_vv"), zero_crossing(rows, "C_ww")
            lv0 = zero_crossing(rows, "C_vv_less_mean") if "C_vv_less_mean" in rows[0] \
                else math.nan
            parts.append(f"alpha = {rows[0]['model.alpha']}, zeta = {rows[0]['model.zeta']}, "
                         f"{FIG3_FIELDS[field]} velocity: C_vv 0 at {sig(lv, 2) or 'none'} ({sig(lv0, 2) or 'none'} less the "
                         f"mean), C_ww 0 at {sig(lw, 2)} diameters")
            length = lv if math.isfinite(lv) else lv0
            ok.append(math.isfinite(length) and 4 / 1.5 <= length <= 4 * 1.5)
        return "; ".join(parts) + (yes(all(ok)) if parts else "")
    return text("cell"), text("local")


def _spread(runs, label):
    """The spread of C_ww's first zero and of C_vv's (less the mean) first zero and fall
    to 0.1 over ``runs`` (each a run's rows), each agreeing if within a factor 1.5."""
    parts = []
    for col, what, level in (("C_ww", "C_ww", 0.0), ("C_vv_less_mean", "C_vv less the mean", 0.0),
                             ("C_vv_less_mean", "C_vv less the mean", 0.1)):
        zs = [z for z in (zero_crossing(rows, col, level) for rows in runs) if math.isfinite(z)]
        if not zs:
            return ""
        parts.append(f"{what} {level:g} at {sig(min(zs), 2)}-{sig(max(zs), 2)} diameters"
                     + yes(max(zs) / min(zs) < 1.5))
    return f"{len(runs)} liquid layers ({label}): " + "; ".join(parts)


def c_fig3_independent():
    """Fig. 3's "largely independent of the details or strength of the active forces":
    over the liquid runs of panels c-f's two families (233 cells, Voronoi fields), or
    of the formulation's zeta line where those are not run."""
    def liquid(rows_list):
        out = []
        for rows in rows_list:
            r = sweep_row(rows[0]["run"])
            if r is not None and r["state"] == "liquid":
                out.append(rows)
        return out

    fam = fig3_lines()
    panels = liquid(list({rows[0]["run"]: rows for pairs in fam.values()
                          for _, rows in pairs}.values()))
    text = {}
    for vel in ("cell", "local"):
        mine = [rows for rows in panels if rows[0]["model.velocity"] == vel]
        if len(mine) >= 2:
            text[vel] = _spread(mine, "panels c-f's alpha = 0 and zeta = 0 families")
            continue
        line = liquid([rows for (v, _, _), runs in fig3_line_runs().items() if v == vel
                       for rows in runs])
        if len(line) >= 2:
            text[vel] = _spread(line, "the zeta line at alpha = 0.01 and the alpha line at "
                                      "zeta = 0.005, omega = 0.01, seeds together")
    return text.get("cell", ""), text.get("local", "")


def t_fig3_lines(_):
    fam = fig3_lines()
    if not fam["zeta"] and not fam["alpha"]:
        return "(not run yet)\n"
    body = []
    for key, pairs in (("zeta", fam["zeta"]), ("alpha", fam["alpha"])):
        for _, rows in pairs:
            r0, sw = rows[0], sweep_row(rows[0]["run"]) or {}
            body.append([("c, d" if key == "zeta" else "e, f"), r0["model.alpha"],
                         r0["model.zeta"], sig(num(sw.get("rearrangement_rate", "nan")), 3),
                         sw.get("state", ""), f"{r0['t_min']}-{r0['t_max']}", r0["frames"],
                         sig(zero_crossing(rows, "C_vv"), 3) or "none",
                         sig(zero_crossing(rows, "C_vv_less_mean"), 3) or "none",
                         sig(zero_crossing(rows, "C_vv_less_mean", 0.1), 3) or "none",
                         sig(zero_crossing(rows, "C_ww"), 3) or "none", r0["run"]])
    return table(["panels", "alpha", "zeta", "rate", "state", "t", "frames",
                  "C_vv first zero (diameters)", "C_vv less the mean",
                  "C_vv less the mean at 0.1", "C_ww first zero", "run"], body)


def t_fig3(_):
    runs = fig3_runs(800)
    if not runs:
        return "(not run yet)\n"
    body = []
    for (name, field), rows in runs.items():
        r0 = rows[0]
        less = "C_vv_less_mean" in r0
        body.append([name, FIG3_FIELDS[field], r0["model.velocity"], r0["model.alpha"], r0["model.zeta"],
                     r0["cells"], f"{r0['box']} x {r0['box']}", f"{r0['t_min']}-{r0['t_max']}",
                     r0["frames"], sig(zero_crossing(rows, "C_vv"), 3) or "none",
                     sig(zero_crossing(rows, "C_ww"), 3) or "none",
                     (sig(zero_crossing(rows, "C_vv_less_mean"), 3) or "none") if less else "",
                     (sig(zero_crossing(rows, "C_ww_less_mean"), 3) or "none") if less else ""])
    return table(["run", "velocity field", "formulation", "alpha", "zeta", "cells", "box", "t", "frames",
                  "C_vv first zero (diameters)", "C_ww first zero",
                  "C_vv less the mean", "C_ww less the mean"], body)


def figure_fig3(path):
    """C_vv and C_ww against r in cell diameters, one line per movie run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = fig3_runs(800)
    if not runs:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.9))
    for (name, field), rows in runs.items():
        if field == "voronoi":       # the check of the Voronoi field: the table has it
            continue
        x = [num(r["r_diameters"]) for r in rows]
        label = (f"{rows[0]['model.velocity']}: alpha = {rows[0]['model.alpha']}, "
                 f"zeta = {rows[0]['model.zeta']}, {FIG3_FIELDS[field]}")
        for ax, col in zip(axes, ("C_vv", "C_ww")):
            line, = ax.plot(x, [num(r[col]) for r in rows], label=label)
            if f"{col}_less_mean" in rows[0]:
                ax.plot(x, [num(r[f"{col}_less_mean"]) for r in rows], ls="--",
                        color=line.get_color(), lw=1)
    for ax, title, panels in zip(axes, ("velocity-velocity", "vorticity-vorticity"),
                                 ("d, f", "c, e")):
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.axvline(4.0, color="C3", ls=":", lw=1)
        ax.set_xlabel("r (cell diameters)")
        ax.set_title(f"{title} (Fig. 3{panels})", fontsize=9)
    for ax in axes:
        ax.set_xlim(0, 6)
    fig.suptitle("800 cells, 200 x 200, omega = 0.005, shape rule; dashed: each frame's mean "
                 "removed; dotted: the paper's ~4 diameters", fontsize=9)
    # below the panels: the curves fall to zero where a legend inside would sit
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7,
               frameon=False)
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_fig3_lines(path):
    """Fig. 3c-f: C_ww and C_vv against r in cell diameters at alpha = 0 by zeta and at
    zeta = 0 by alpha (233-cell runs, Voronoi fields; dashed: less each frame's mean)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fam = fig3_lines()
    if not fam["zeta"] and not fam["alpha"]:
        return None
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.4), sharex=True)
    for row, (key, other) in enumerate((("zeta", "alpha"), ("alpha", "zeta"))):
        pairs = fam[key]
        cmap = plt.get_cmap("viridis")
        for k, (value, rows) in enumerate(pairs):
            x = [num(r["r_diameters"]) for r in rows]
            state = (sweep_row(rows[0]["run"]) or {}).get("state", "")
            colour = cmap(k / max(1, len(pairs) - 1))
            for ax, col in zip(axes[row], ("C_ww", "C_vv")):
                ax.plot(x, [num(r[col]) for r in rows], color=colour,
                        label=f"{key} = {value:g} ({state})")
                ax.plot(x, [num(r[f"{col}_less_mean"]) for r in rows], color=colour,
                        ls="--", lw=1)
        for ax, col, panel in zip(axes[row], ("vorticity", "velocity"),
                                  ("ce"[row], "df"[row])):
            ax.axhline(0.0, color="0.5", lw=0.8)
            ax.axvline(4.0, color="C3", ls=":", lw=1)
            ax.set_title(f"({panel}) {col}-{col} correlation, {other} = 0", fontsize=9)
            ax.set_xlim(0, 6.75)
        axes[row][1].legend(fontsize=7, frameon=False)
    for ax in axes[1]:
        ax.set_xlabel("r (cell diameters)")
    fig.suptitle("Fig. 3c-f, local formulation: 233 cells, 108 x 108, omega = 0.005, shape "
                 "rule, t = 10000-30000, one seed\ndashed: each frame's mean removed; "
                 "dotted: the paper's ~4 diameters", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


CLAIMS = [
    ("4c", "\"a sharp crossover between jammed and liquid dynamics as a function of zeta\" "
     "(alpha = 0.01); Fig. 5a: \"around zeta = 0.025 which corresponds to the crossover\"",
     both(c_crossover)),
    ("4c", "\"very similar behaviour is seen for all choices of the polarity alignment\"",
     both(c_rules)),
    ("4a", "jammed at alpha = 0.02, zeta = 0 (omega = 0.005)", c_point(0.02, 0.0, "jammed")),
    ("4b", "liquid at alpha = 0, zeta = 0.04 (omega = 0.005)", c_point(0.0, 0.04, "liquid")),
    ("Movie 1", "alpha = 0, zeta = 0.034: \"near the unjamming border\"",
     c_movie("movie1", "border", 0.0, 0.034)),
    ("Movie 2", "alpha = 0.062, zeta = 0: \"near the unjamming border\"",
     c_movie("movie2", "border", 0.062, 0.0)),
    ("Movie 3", "alpha = 0, zeta = 0.044: \"the liquid phase driven by inter-cellular forces\"",
     c_movie("movie3", "liquid")),
    ("Movie 4", "alpha = 0.08, zeta = 0, velocity rule: \"flocking\"",
     c_movie("movie4", "flocking")),
    ("Movies 1, 3", "\"the clear increase in cell extension with the active inter-cellular "
     "force\" (alpha = 0, zeta = 0.034 and 0.044; D up by 10 % or more)", c_movie_extension),
    ("4d", "\"a much smoother increase in the rearrangement rate\" with alpha at zeta = 0.06",
     strong_evidence(STRONG_ALPHA_SWEEPS, rate_alpha_smooth)),
    ("5a", "\"the increase of D with zeta is particularly pronounced around zeta = 0.025\"",
     both(c_d_steepest)),
    ("5b", "D \"steadily increases\" with omega at zeta = 0.06, \"to a lesser extent\"",
     strong_evidence(OMEGA_SWEEPS, d_omega_rises)),
    ("5c", "at zeta = 0.005 \"the polar forces can themselves cause significant elongations\"",
     alpha_evidence(d_alpha)),
    ("5d", "at zeta = 0.06 \"adding polar forces has the opposite effect of reducing D\"",
     with_other_rules(STRONG_ALPHA_SWEEPS, d_alpha_falls)),
    ("6a", "\"the cell speed increases linearly with the strength of the polar force\" "
     "(V / alpha constant within 25 %)", alpha_evidence(v_alpha)),
    ("6b", "speed rises with zeta, \"a sharp change in the rate of increase around zeta ~ "
     "0.25\" (0.025 meant: \"again corresponding to the transition\")", both(c_v_zeta)),
    ("6c, 2d", "flocking (V_a > 0.15) at strong polar force \"just for the case velocity\" "
     "(zeta = 0.005)", c_flocking),
    ("2d", "\"The flocking state can be either liquid-like where cells rearrange within the "
     "flock or, for larger polar forces, solid-like\" (velocity rule, zeta = 0.005)",
     c_flock_kinds),
    ("6d", "\"inter-cellular driving acts to destroy the flocking\" (alpha = 0.01)",
     both(c_flock_zeta)),
    ("2d", "\"The flocking state can be either liquid-like where cells rearrange within the "
     "flock or, for larger polar forces, solid-like where they retain their positions\" "
     "(the stability diagram, 6 x 6, J_pol = 0.1, omega = 0.005)", c_diagram_flock_kinds),
    ("2d", "\"The flocking state is seen for strong polar forces, but is destroyed as the "
     "strength of the inter-cellular activity is increased\" (the stability diagram)",
     c_diagram_flock_destroyed),
    ("2c", "\"case Brownian is very similar\" (the caption; the text: \"Active Brownian "
     "dynamics of the polarisation (case Brownian) gives a very similar stability "
     "diagram\"; jammed or liquid by the rate, 0.15)", c_brownian_like_shape),
    ("2c", "no flocking state in the shape rule's diagram (flocking: V_a > 0.15; zeta = 0, "
     "alpha = 0.01)", both(c_jammed_vicsek)),
    ("3", "velocity and vorticity correlations \"persist over ~ 4 cell diameters\" "
     "(800 cells; C_vv's first zero within a factor 1.5 of 4)", c_fig3),
    ("3", "correlations \"largely independent of the details or strength of the active "
     "forces\" (233 cells, Voronoi fields; each length within a factor 1.5 over the liquid "
     "runs of panels c-f's families, or of the zeta and alpha lines at omega = 0.01 where "
     "those are not run)",
     c_fig3_independent),
]


def t_claims(_):
    body = []
    for fig, quote, evidence in CLAIMS:
        rigid, local = evidence()
        body.append([fig, quote, rigid or "not run", local or "not run"])
    return table(["Fig.", "the paper", "rigid cells (`cell`), 233 cells",
                  "local formulation (`local`), 233 cells"], body)


def line_table(sweeps, x, xlabel):
    """The table of :func:`t_line` over the runs of ``sweeps`` along ``x``."""
    def t(_):
        rows = rows_with_set(sweeps, ("model.polarity.mode",))
        return t_line(rows, x, xlabel) if rows else "(no runs yet)\n"
    return t


def t_compute(_):
    """The compute each results file's runs took: their ``wall`` summed (one core
    each); blank ``status``: the rows of a script, not of a sweep."""
    out, total = [], 0.0
    for p in sorted(RESULTS.glob("*.csv")):
        rows = read(p.stem)
        if not rows or "wall" not in rows[0]:
            continue
        count = defaultdict(int)
        for r in rows:
            st = r.get("status") or ""
            count["copied" if st.startswith("copied") else st] += 1
        hours = sum(num(r["wall"]) for r in rows if r["wall"]) / 3600.0
        total += hours
        out.append([f"`{p.name}`", str(len(rows)), str(count["ran"] + count["done"] + count[""]),
                    str(count["resumed"]), str(count["failed"]), str(count["copied"]),
                    f"{hours:.2f}"])
    out.append(["all", "", "", "", "", "", f"{total:.1f}"])
    return table(["results", "rows", "ran", "resumed", "stopped by a guard", "copied",
                  "core-hours"], out)


def t_sweeps(_):
    """Where each sweep file stands against its committed table (runs/sweeps/*.toml at
    full size): the runs of its grid, those with a row (finished, or stopped by a guard:
    ``state = diverged``, which a restarted sweep tries again), those not run, and the
    median compute of its runs that ran (``ran``, ``done`` or ``resumed``: copied rows
    and relaxations read from the store cost nearly nothing), times the runs not run."""
    from spectralcells import sweep as sweeps

    out = []
    for path in sorted(SWEEPS.glob("*.toml")):
        sw = sweeps.load(path)
        n = len(sw.points())
        csv_path = Path(sw.csv).resolve() if sw.csv else None
        if csv_path is None or csv_path.parent != RESULTS.resolve():
            out.append([f"`{path.name}`", "not committed", str(n), "", "", str(n), "", ""])
            continue
        rows = list(sweeps.committed_rows(sw, read(csv_path.stem)).values())
        finished = len(ran(rows))
        walls = [num(r["wall"]) for r in rows
                 if r.get("status") in ("ran", "done", "resumed") and r.get("wall")]
        left = n - len(rows)
        cost = ["", ""]
        if walls:
            median = statistics.median(walls) / 3600.0
            cost = [f"{median:.2f}", f"{median * left:.1f}" if left else ""]
        out.append([f"`{path.name}`", f"`{csv_path.name}`", str(n), str(finished),
                    str(len(rows) - finished), str(left)] + cost)
    return table(["sweep file", "results", "runs", "finished", "stopped by a guard",
                  "not run", "core-hours a run (median)", "core-hours left at it"], out)


TABLES = {
    "compute": t_compute, "sweeps": t_sweeps,
    "zeta_line": t_zeta_line, "discrepancy": t_discrepancy, "fig4ab": t_fig4ab,
    "box_check": t_box_check, "box_check_local": t_box_check_local,
    "grid_local": t_grid_local, "step_local_strong": t_step_local_strong,
    "seeds_local_strong": t_seeds_local_strong,
    "box_check_strong": t_box_check_strong, "box_check_local_strong": t_box_check_local_strong,
    "dpol": t_dpol, "window_check": t_window_check,
    "crossover": t_crossover, "size": t_size, "size_800": t_size_800,
    "size_3728": t_size_3728, "relax": t_relax, "fig2c_axes": t_fig2c_axes,
    "claims": t_claims, "alpha_line": line_table(ALPHA_SWEEPS, "model.alpha", "alpha"),
    "fig3": t_fig3, "fig3_lines": t_fig3_lines, "fig3_zeta_lines": t_fig3_zeta_lines,
    "stabilised": t_stabilised, "movies": t_movies, "polar": t_polar,
    "diagrams": t_diagrams, "brownian_shape": t_brownian_shape,
    "rules_seeds": t_rules_seeds, "fd_deformation": t_fd_deformation,
    "window_size": t_window_size, "window_size_strong": t_window_size_strong,
    "squeeze_local": t_squeeze_local, "spike_local": t_spike_local,
    "alpha_step": t_alpha_step,
    "strong_alpha_line": line_table(STRONG_ALPHA_SWEEPS, "model.alpha", "alpha"),
    "omega_line": line_table(OMEGA_SWEEPS, "model.omega", "omega")}


def figure_line(rows, x, path, title, paper_x=None):
    """Mean ± standard error against ``x`` for each formulation and polarity rule."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(14, 3.4))
    groups = defaultdict(list)
    for (group, xv), rs in points(rows, x).items():
        groups[group].append((xv, rs))
    for ax, o in zip(axes, OBS):
        for (vel, mode), pts in groups.items():
            xs = [p[0] for p in pts]
            ms = [mean_se(r[o] for r in p[1]) for p in pts]
            if o == "rearrangement_rate":
                ms = [(max(m, 1e-4), se, n) for m, se, n in ms]
            ax.errorbar(xs, [m[0] for m in ms],
                        yerr=[m[1] if math.isfinite(m[1]) else 0.0 for m in ms],
                        marker="o" if vel == "local" else "s", ms=4, capsize=2,
                        ls="-" if vel == "local" else "--", label=f"{vel}, {mode}")
        if o == "rearrangement_rate":
            ax.axhline(0.15, color="0.5", ls=":", lw=1)
            ax.set_yscale("log")    # a rate of 0 (no change at all) sits on the floor
            ax.set_ylim(bottom=1e-4)
        if o == "speed":
            ax.set_yscale("log")
        if o == "vicsek":
            ax.axhline(0.15, color="0.5", ls=":", lw=1)
        if paper_x is not None:
            ax.axvline(paper_x, color="C3", ls=":", lw=1)
        ax.set_xlabel(x.split(".")[-1])
        ax.set_ylabel(LABELS[o])
    axes[0].legend(fontsize=7, title="model.velocity, polarity", title_fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure_crossover(path):
    """The rate against zeta of every line that places the crossover: both formulations
    on 233 cells, the local one on 58 (per cell, scaled to 233) and at Fig. 2c's
    parameters (alpha = 0, omega = 0.005); the thresholds 0.15 and 1.5 dotted."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = [("rigid cells, 233", [r for r in read("zeta_line")], 1.0, "s--"),
             ("local, 233", local_line(), 1.0, "o-"),
             ("local, 58 (x 233/58)", read_all(SMALL_LINE), PAPER_CELLS / 58, "^-"),
             ("local, alpha = 0, omega = 0.005, 233", read("fig2c_local_zeta"), 1.0, "D:")]
    fig, ax = plt.subplots(figsize=(6.2, 4.2))
    for label, rows, scale, style in lines:
        rows = ran(rows)
        if not rows:
            continue
        pts = [(z, mean_se(num(r["rearrangement_rate"]) * scale for r in rs))
               for (_, z), rs in points(rows, "model.zeta", by=()).items()]
        ax.errorbar([p[0] for p in pts], [max(p[1][0], 1e-4) for p in pts],
                    yerr=[p[1][1] if math.isfinite(p[1][1]) else 0.0 for p in pts],
                    fmt=style, ms=4, capsize=2, label=label)
    for t in THRESHOLDS:
        ax.axhline(t, color="0.5", ls=":", lw=1)
    ax.axvline(0.025, color="C3", ls=":", lw=1, label="the paper's crossover (Fig. 4c)")
    ax.axvline(0.034, color="C4", ls=":", lw=1, label="Movie 1: near the boundary")
    ax.set_yscale("log")
    ax.set_ylim(bottom=1e-4)
    ax.set_xlabel("zeta")
    ax.set_ylabel("rearrangement rate (cells per unit time, 233 cells)")
    ax.legend(fontsize=7)
    ax.set_title("Where the layer unjams: full protocol, mean ± se over seeds", fontsize=9)
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def strong_protocols(rows):
    """A zeta = 0.06 figure's title part: the protocol of each formulation that has
    finished runs among ``rows`` (rigid cells on windows of 48 over t = 10000-30000, the
    local formulation on windows of 64 at h = 0.5 over t = 1000-2000)."""
    protocol = {"cell": "cell: t = 10000-30000, windows of 48",
                "local": "local: t = 1000-2000, windows of 64 at h = 0.5"}
    return "; ".join(text for v, text in protocol.items()
                     if any(r.get("model.velocity") == v for r in ran(rows)))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if stale")
    a = p.parse_args(argv)
    md = ROOT / "runs" / "RESULTS.md"
    old = md.read_text()
    new = render(old, RESULTS, "runs/RESULTS.md", TABLES)
    if a.check:
        if new != old:
            print("runs/RESULTS.md has stale tables: run runs/make_results.py", file=sys.stderr)
            return 1
        return 0
    md.write_text(new)
    rows = zeta_rows()
    if rows:
        print(figure_line(rows, "model.zeta", FIGURES / "zeta_line_full.png",
                          "233 cells, 108 x 108, relax 2000, t = 10000-30000 (local zeta >= 0.04: "
                          "h = 0.5, windows of 64, t = 1000-3000); alpha = omega = 0.01, "
                          "J_pol = 0.12 (Figs. 4c, 5a, 6b, 6d); dotted red: the paper's "
                          "crossover zeta ~ 0.025", paper_x=0.025))
    rows = alpha_rows()
    if rows:
        print(figure_line(rows, "model.alpha", FIGURES / "alpha_line_full.png",
                          "233 cells, 108 x 108, relax 2000, t = 10000-30000; zeta = 0.005, "
                          "omega = 0.01, J_pol = 0.12 (Figs. 5c, 6a, 6c)"))
    rows = read_all(STRONG_ALPHA_SWEEPS)
    if rows:
        # each other rule's line starts from the shape rule's alpha = 0 (the same runs)
        print(figure_line(with_shared_start(rows), "model.alpha",
                          FIGURES / "alpha_line_zeta0.06_full.png",
                          "233 cells, 108 x 108, relax 2000; zeta = 0.06, omega = 0.01, "
                          "J_pol = 0.1 (Figs. 4d, 5d); " + strong_protocols(rows)))
    rows = rows_with_set(OMEGA_SWEEPS, ("model.polarity.mode",))
    if rows:
        print(figure_line(rows, "model.omega", FIGURES / "omega_line_full.png",
                          "233 cells, 108 x 108, relax 2000; zeta = 0.06, alpha = 0.01, "
                          "J_pol = D_pol = 0.12 (Fig. 5b); " + strong_protocols(rows)))
    print(figure_crossover(FIGURES / "crossover.png"))
    for name, title in DIAGRAMS:
        drawn = figure_diagram(name, title, FIGURES / f"{name}_full.png")
        if drawn:
            print(drawn)
    fig3 = figure_fig3(FIGURES / "fig3_correlations.png")
    if fig3:
        print(fig3)
    lines = figure_fig3_lines(FIGURES / "fig3_lines.png")
    if lines:
        print(lines)
    fd = figure_fd_deformation(FIGURES / "fd_deformation.png")
    if fd:
        print(fd)
    print(f"wrote {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
