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
import math
import statistics
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))

from make_tables import dt_str, num, render, sig, table  # noqa: E402

RESULTS = ROOT / "runs" / "results"
FIGURES = ROOT / "runs" / "figures"
OBS = ("rearrangement_rate", "deformation", "speed", "vicsek")
LABELS = {"rearrangement_rate": "rearrangement rate", "deformation": "deformation D",
          "speed": "speed V", "vicsek": "Vicsek order V_a"}
PAPER_CELLS = 233
# the sweeps of the zeta line (Figs. 4c, 5a, 6b, 6d): both formulations, all polarity rules
ZETA_SWEEPS = ("zeta_line", "zeta_line_rules", "zeta_line_local", "zeta_line_local_w48",
               "zeta_line_local_strong")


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


def t_line(rows, x, xlabel):
    body = []
    for (group, xv), rs in points(rows, x).items():
        ran = [r for r in rs if r.get("state") != "diverged"]
        cells = [group[0], group[1], f"{xv:g}", str(len(ran))]
        for o in OBS:
            cells.append(pm(*mean_se(r[o] for r in rs)[:2]))
        rate = mean_se(r["rearrangement_rate"] for r in rs)[0]
        cells.append("" if not math.isfinite(rate) else "jammed" if rate < 0.15 else "liquid")
        cells.append(states(rs))
        body.append(cells)
    return table(["velocity", "polarity", xlabel, "seeds", "rate (cells/time)", "D", "V",
                  "V_a", "by the rate", "state label"], body)


def zeta_rows():
    return [r for name in ZETA_SWEEPS for r in read(name)]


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
                   "jammed" if num(r["rearrangement_rate"]) < 0.15 else "liquid",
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


def t_dpol(_):
    rows = read("zeta_line_local_dpol")
    if not rows:
        return "(not run yet)\n"
    body = []
    for (group, zeta), rs in points(rows, "model.zeta", by=("model.polarity.D_pol",)).items():
        r = rs[0]
        body.append([group[0], f"{zeta:g}"] + [sig(r[o]) for o in OBS] +
                    ["" if r.get("state") == "diverged" else
                     "jammed" if num(r["rearrangement_rate"]) < 0.15 else "liquid"])
    return table(["D_pol", "zeta", "rate", "D", "V", "V_a", "by the rate"], body)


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


TABLES = {"zeta_line": t_zeta_line, "discrepancy": t_discrepancy, "fig4ab": t_fig4ab,
          "box_check": t_box_check, "dpol": t_dpol, "window_check": t_window_check}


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
                          "233 cells, 108 x 108, relax 2000, t = 10000-30000; alpha = omega = "
                          "0.01, J_pol = 0.12 (Figs. 4c, 5a, 6b, 6d); dotted red: the paper's "
                          "crossover zeta ~ 0.025", paper_x=0.025))
    print(f"wrote {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
