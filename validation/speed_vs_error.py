"""Speed against error: the spectral solver and the finite-difference reference on the
validation scenes, measured in one run on one machine.

    python validation/speed_vs_error.py           # full study (make validate)
    python validation/speed_vs_error.py --quick   # reduced table (make validate-quick)

Runs the convergence studies of :mod:`convergence` for every scene (``--scenes`` to
pick), then writes

* ``validation/results/speed_vs_error.csv`` (``--quick``: ``speed_vs_error_quick.csv``):
  one row per run, ``scene,velocity,study,method,scheme,h,dt,error,com_error,
  wall_s_per_time,stable,time_error,time_com_error,largest_stable``;
* ``validation/results/work_precision.png``: wall time per unit of simulated time
  against the error, log-log, one panel per scene;
* ``validation/results/convergence.png``: error against ``h`` and against ``dt``;
* ``validation/REPORT.md`` (``--quick``: ``results/REPORT_quick.md``), generated from
  the numbers above.
"""
from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import os
import platform
import sys
import time as _time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import HERE, RESULTS  # noqa: E402
from convergence import CONFIG, Study, fmt, space_table, time_orders, time_table  # noqa: E402

COLUMNS = ("scene", "velocity", "study", "method", "scheme", "h", "dt", "error", "com_error",
           "wall_s_per_time", "stable", "time_error", "time_com_error", "largest_stable")
LEVELS = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 1e-4, 1e-6)


# ---------------------------------------------------------------------------------------
# speed-up at fixed error

def cheapest(rows, method, level, key="error"):
    """The cheapest stable run of ``method`` whose error is at most ``level``."""
    ok = [r for r in rows if r["method"] == method and r["stable"] and r[key] <= level]
    return min(ok, key=lambda r: r["wall_s_per_time"]) if ok else None


def speedups(rows, key="error"):
    """``[(level, spectral_row, fd_row, ratio, lower_bound)]``; where FD never reached the
    level, ``ratio`` is ``None`` and ``lower_bound`` is the finest FD run's cost over the
    spectral cost (FD would need more)."""
    out = []
    fd_rows = [r for r in rows if r["method"] == "fd" and r["stable"]]
    for level in LEVELS:
        sp = cheapest(rows, "spectral", level, key)
        if sp is None:
            continue
        fd = cheapest(rows, "fd", level, key)
        if fd is not None:
            out.append((level, sp, fd, fd["wall_s_per_time"] / sp["wall_s_per_time"], None))
        elif fd_rows:
            best = min(fd_rows, key=lambda r: r[key])
            out.append((level, sp, best, None, best["wall_s_per_time"] / sp["wall_s_per_time"]))
    return out


def speedup_table(rows, key="error"):
    lines = ["| error <= | spectral: cheapest run | s per unit time | FD: cheapest run | "
             "s per unit time | spectral faster by |", "|---|---|---|---|---|---|"]
    for level, sp, fd, ratio, lower in speedups(rows, key):
        spd = f"{sp['scheme']} h={sp['h']:g} dt={sp['dt']:g}"
        if ratio is not None:
            fdd = f"h={fd['h']:g} dt={fd['dt']:g}"
            lines.append(f"| {level:g} | {spd} | {sp['wall_s_per_time']:.3g} | {fdd} | "
                         f"{fd['wall_s_per_time']:.3g} | {ratio:.3g}x |")
        else:
            fdd = f"not reached (finest: h={fd['h']:g}, error {fmt(fd[key])})"
            lines.append(f"| {level:g} | {spd} | {sp['wall_s_per_time']:.3g} | {fdd} | "
                         f"{fd['wall_s_per_time']:.3g} | > {lower:.3g}x |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# figures

def _label(r):
    return "FD (Heun)" if r["method"] == "fd" else f"spectral {r['scheme']}"


def plot_work_precision(rows, scenes, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(scenes)
    cols = min(n, 2)
    fig, axes = plt.subplots((n + 1) // 2, cols, figsize=(6.2 * cols, 4.6 * ((n + 1) // 2)),
                             squeeze=False)
    styles = {}
    markers = "osD^v<>ph*"
    for ax, name in zip(axes.flat, scenes):
        rs = [r for r in rows if r["scene"] == name and r["stable"] and math.isfinite(r["error"])
              and r["error"] > 0 and r["study"] != "stability"]
        for vel, fill in (("cell", True), ("local", False)):
            groups = {}
            for r in rs:
                if r["velocity"] == vel:
                    groups.setdefault(_label(r), []).append(r)
            for lab, g in groups.items():
                if lab not in styles:
                    styles[lab] = (markers[len(styles) % len(markers)], f"C{len(styles) % 10}")
                m, c = styles[lab]
                g = sorted(g, key=lambda r: r["error"])
                ax.loglog([r["error"] for r in g], [r["wall_s_per_time"] for r in g], m,
                          color=c, mfc=c if fill else "none", ls="none",
                          label=f"{lab} ({vel})")
        ax.set_title(name)
        ax.set_xlabel("relative L2 error of phi (vs converged spectral run)")
        ax.set_ylabel("wall s per unit simulated time")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle("work-precision: filled = cell formulation, open = local", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_convergence(rows, scenes, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(scenes)
    fig, axes = plt.subplots(2, n, figsize=(4.2 * n, 7.5), squeeze=False)
    for j, name in enumerate(scenes):
        ax = axes[0, j]
        for vel, ls in (("cell", "-"), ("local", "--")):
            for method, m in (("spectral", "o"), ("fd", "s")):
                rs = sorted([r for r in rows if r["scene"] == name and r["velocity"] == vel
                             and r["study"] == "space" and r["method"] == method
                             and r["error"] > 0], key=lambda r: r["h"])
                if rs:
                    ax.loglog([r["h"] for r in rs], [r["error"] for r in rs], m + ls,
                              label=f"{method} ({vel})")
        ax.set_title(f"{name}: space")
        ax.set_xlabel("h")
        ax.set_ylabel("phi error")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        ax = axes[1, j]
        for vel, ls in (("cell", "-"), ("local", "--")):
            sub = [r for r in rows if r["scene"] == name and r["velocity"] == vel]
            for scheme, seq in time_orders(sub).items():
                pts = [(d, e) for d, e, *_ in seq if e > 0 and math.isfinite(e)]
                if pts:
                    ax.loglog(*zip(*pts), "o" + ls, ms=3, label=f"{scheme} ({vel})")
        ax.set_title(f"{name}: time, h = 1")
        ax.set_xlabel("dt")
        ax.set_ylabel("phi error vs dt_ref run")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------
# report

def report(rows, stabs, cfgs, mode, wall, csv_path, figs):
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = "python validation/speed_vs_error.py" + (" --quick" if mode == "quick" else "")
    L = [f"# Validation report{' (quick)' if mode == 'quick' else ''}",
         "",
         f"Generated by `{cmd}` on {now} in {wall / 60:.1f} min on {platform.machine()} "
         f"({os.cpu_count()} cores, shared with other jobs: timings are medians of repeats "
         "for short runs, single measurements otherwise, and ratios are more reliable than "
         "absolute values). Every number below comes from that one run; the raw table is "
         f"`{csv_path.relative_to(HERE.parent)}`.",
         "",
         "## What is compared",
         "",
         "* **spectral**: `spectralcells` (Fourier operators, IMEX `sbdf1`/`sbdf2`/`cnab2`; "
         "in the cell formulation advection by exact Fourier translation (`translate`, the "
         "default) or explicitly (`explicit`)).",
         "* **FD**: `validation/fd_reference.py`, an independent implementation of the same "
         "equations (second-order central differences, five-point Laplacian, explicit Heun), "
         "sharing only the scene reader with the solver.",
         "* **scenes** (`validation/scenes/`, no noise): `one_cell` (CH + area), `two_cells` "
         "(polar push, repulsion, adhesion, passive force), `seven_cells` (zeta > 0, shape "
         "polarity), `monolayer` (233 cells, paper parameters, velocity polarity, D_pol = 0, "
         "from a cached passive relaxation). Cell and local velocity formulations where listed.",
         "* **error**: relative L2 of `phi` over all cells at the final time, against the "
         "finest spectral run (SBDF2 at `dt_ref`) after Fourier interpolation onto its grid; "
         "**CoM**: the largest centre-of-mass distance over cells and frames, in units of the "
         "paper's spacing h = 1. Time errors are against the spectral run at the same `h` and "
         "`dt_ref`.",
         "* **stable**: the run finished its duration with `phi` finite and inside "
         "[-0.5, 1.5] and ended within relative error 0.5. Largest stable `dt` is searched "
         "on the ladder " + ", ".join(f"{d:g}" for d in (4, 2.5, 2, 1.25, 1, 0.8, 0.5, 0.4,
                                                           0.25, 0.2, 0.1, 0.05, 0.04, 0.025))
         + ", ... at h = 1.",
         "",
         f"Figures: `{figs[0].name}` (work-precision), `{figs[1].name}` (convergence).",
         ""]
    L += ["## Speed at fixed error", "",
          "Cheapest run (wall seconds per unit of simulated time) that reaches each error "
          "level, among all runs of the scene (both formulations pooled; all spectral "
          "schemes, h and dt; FD at each h with its stable dt). Where FD reached no run that "
          "accurate the ratio is a lower bound (the finest FD run's cost).", ""]
    for name in cfgs:
        for vel in cfgs[name]["velocities"]:
            rs = [r for r in rows if r["scene"] == name and r["velocity"] == vel]
            L += [f"### {name} ({vel})", "", speedup_table(rs), ""]
    L += ["## Convergence", ""]
    for name in cfgs:
        for vel in cfgs[name]["velocities"]:
            rs = [r for r in rows if r["scene"] == name and r["velocity"] == vel]
            c = cfgs[name]
            L += [f"### {name} ({vel})", "",
                  f"Space (spectral: SBDF2, dt = {c['dt_ref']:g} for every h; FD: Heun at "
                  "the dt shown):", "", space_table(rs), "",
                  "Time at h = 1: error against the dt_ref run at h = 1 (observed order in "
                  "brackets):", "", time_table(rs), ""]
            if (name, vel) in stabs and stabs[(name, vel)]:
                st = stabs[(name, vel)]
                L += ["Largest stable dt at h = 1: " + ", ".join(
                    f"{k} {v:g}" if v is not None else f"{k} none" for k, v in st.items()), ""]
    return "\n".join(L) + "\n"


def write_csv(rows, path):
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v)
                        for k, v in dict(r, largest_stable=r.get("largest_stable", "")).items()})


def main(argv=None):
    p = argparse.ArgumentParser(description="speed against error of the spectral solver "
                                            "and the FD reference")
    p.add_argument("--quick", action="store_true", help="reduced study (minutes)")
    p.add_argument("--scenes", nargs="*", help="subset of scenes")
    p.add_argument("--findings", default=str(RESULTS / "findings.md"),
                   help="hand-written findings appended to the report when present")
    a = p.parse_args(argv)
    mode = "quick" if a.quick else "full"
    cfgs = {k: v for k, v in CONFIG[mode].items() if not a.scenes or k in a.scenes}
    t0 = _time.perf_counter()
    rows, stabs = [], {}
    for name, cfg in cfgs.items():
        for vel in cfg["velocities"]:
            print(f"{name} ({vel}) ...", flush=True)
            st = Study(name, vel, cfg, log=lambda s: print(s, flush=True))
            stabs[(name, vel)] = st.all()
            rows += st.rows
    wall = _time.perf_counter() - t0
    suffix = "_quick" if a.quick else ""
    csv_path = RESULTS / f"speed_vs_error{suffix}.csv"
    write_csv(rows, csv_path)
    figs = (RESULTS / f"work_precision{suffix}.png", RESULTS / f"convergence{suffix}.png")
    plot_work_precision(rows, list(cfgs), figs[0])
    plot_convergence(rows, list(cfgs), figs[1])
    text = report(rows, stabs, cfgs, mode, wall, csv_path, figs)
    if Path(a.findings).is_file():
        text += "\n" + Path(a.findings).read_text()
    out = HERE / "REPORT.md" if not a.quick else RESULTS / "REPORT_quick.md"
    out.write_text(text)
    print(f"wrote {csv_path}, {figs[0]}, {figs[1]}, {out} ({wall / 60:.1f} min)")


if __name__ == "__main__":
    main()
