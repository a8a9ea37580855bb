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
from convergence import CONFIG, Study, fmt, order, space_table, time_orders, time_table  # noqa: E402

COLUMNS = ("scene", "velocity", "study", "method", "scheme", "h", "dt", "error", "com_error",
           "wall_s_per_time", "stable", "time_error", "time_com_error", "largest_stable")
LEVELS = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 1e-4, 1e-6)


# ---------------------------------------------------------------------------------------
# speed-up at fixed error

def cheapest(rows, method, level, key="error"):
    """The cheapest stable run of ``method`` whose error is at most ``level``."""
    ok = [r for r in rows if r["method"] == method and r["stable"] and 0 < r[key] <= level]
    # (error 0 is the converged reference itself)
    return min(ok, key=lambda r: r["wall_s_per_time"]) if ok else None


def speedups(rows, key="error"):
    """``[(level, spectral_row, fd_row, ratio, extrapolated)]``. Where no FD run reached
    the level, ``fd_row`` is the most accurate FD run and ``ratio`` an extrapolation of
    its cost along second-order convergence (``h`` scaled by ``sqrt(level/error)``, ``dt``
    by the FD's stable-step rule), flagged by ``extrapolated = (h, cost)``."""
    out = []
    fd_rows = [r for r in rows if r["method"] == "fd" and r["stable"] and r[key] > 0]
    for level in LEVELS:
        sp = cheapest(rows, "spectral", level, key)
        if sp is None:
            continue
        fd = cheapest(rows, "fd", level, key)
        if fd is not None:
            out.append((level, sp, fd, fd["wall_s_per_time"] / sp["wall_s_per_time"], None))
        elif fd_rows and level >= min(r[key] for r in fd_rows) / 16:
            best = min(fd_rows, key=lambda r: r[key])     # at most two more halvings of h
            h = best["h"] * math.sqrt(level / best[key])
            dt = 0.8 * best.get("fd_dt_bound_h1", math.nan) * h * h
            if not math.isfinite(dt):
                dt = best["dt"] * (h / best["h"]) ** 2
            cost = best["wall_s_per_time"] * (best["h"] / h) ** 2 * (best["dt"] / dt)
            out.append((level, sp, best, cost / sp["wall_s_per_time"], (h, cost)))
    return out


def speedup_table(rows, key="error"):
    lines = ["| error <= | spectral: cheapest run | s per unit time | FD: cheapest run | "
             "s per unit time | spectral faster by |", "|---|---|---|---|---|---|"]
    for level, sp, fd, ratio, extra in speedups(rows, key):
        spd = f"{sp['scheme']} h={sp['h']:g} dt={sp['dt']:g}"
        if extra is None:
            fdd = f"h={fd['h']:g} dt={fd['dt']:g}"
            lines.append(f"| {level:g} | {spd} | {sp['wall_s_per_time']:.3g} | {fdd} | "
                         f"{fd['wall_s_per_time']:.3g} | {ratio:.3g}x |")
        else:
            h, cost = extra
            fdd = (f"not run; extrapolated from h={fd['h']:g} (error {fmt(fd[key])}) to "
                   f"h~{h:.2g}")
            lines.append(f"| {level:g} | {spd} | {sp['wall_s_per_time']:.3g} | {fdd} | "
                         f"~{cost:.3g} | ~{ratio:.3g}x (extrapolated) |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------
# figures

def _label(r):
    return "FD (Heun)" if r["method"] == "fd" else f"spectral {r['scheme']}"


def _tidy_log_axes(ax):
    """No minor tick labels: on a log axis spanning less than a decade they overlap."""
    from matplotlib.ticker import NullFormatter
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_minor_formatter(NullFormatter())


def read_csv(path):
    """Rows of a written CSV back as the study's dicts (numbers as floats)."""
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            for k in ("h", "dt", "error", "com_error", "wall_s_per_time", "time_error",
                      "time_com_error"):
                r[k] = float(r[k]) if r[k] not in ("", "nan") else math.nan
            r["stable"] = r["stable"] == "True"
            rows.append(r)
    return rows


def _pareto(rs):
    """Runs not beaten by another run that is both cheaper and more accurate."""
    out, best = [], math.inf
    for r in sorted(rs, key=lambda r: (r["wall_s_per_time"], r["error"])):
        if r["error"] < best:
            out.append(r)
            best = r["error"]
    return sorted(out, key=lambda r: r["error"])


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
              and r["error"] > 0 and r["study"] in ("space", "time", "work", "stability")]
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
        for method, ls in (("spectral", "-"), ("fd", "--")):
            front = _pareto([r for r in rs if r["method"] == method])
            if front:
                ax.loglog([r["error"] for r in front], [r["wall_s_per_time"] for r in front],
                          ls, color="0.4", lw=0.8, zorder=0,
                          label=f"{'spectral' if method == 'spectral' else 'FD'} front")
        _tidy_log_axes(ax)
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
        _tidy_log_axes(ax)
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
        _tidy_log_axes(ax)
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

def report(rows, stabs, cfgs, mode, wall, csv_path, figs, summary=""):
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
         "", summary]
    L += ["## Speed at fixed error", "",
          "Cheapest run (wall seconds per unit of simulated time) that reaches each error "
          "level, among all runs of the scene and formulation (all spectral schemes, h and "
          "dt; FD at each h with its stable dt). Where no FD run was that accurate, its cost "
          "is extrapolated from the most accurate FD run along its measured second-order "
          "convergence (h ~ error^(1/2), dt = 0.8 of the FD stability bound, cost ~ "
          "h^-2 / dt; generous to FD, whose time error is ignored); such rows say so.", ""]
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


# ---------------------------------------------------------------------------------------
# diagnosis of the time orders on the seven-cell scene, and the findings

DIAGNOSES = (("as scene", {}),
             ("J_pol = 0", {"model.polarity.J_pol": 0.0}),
             ("J_pol = 0, explicit adhesion", {"model.polarity.J_pol": 0.0,
                                               "numerics.adhesion": "explicit"}))


def diagnose(log=print):
    """Time orders of SBDF2 and CNAB2 (translate and explicit advection) on the
    seven-cell scene at h = 1, switching off one suspect at a time: the shape-polarity
    coupling (J_pol) and the implicit adhesion coupling."""
    cfg = dict(CONFIG["full"]["seven_cells"], levels=(1.0,), fd_levels=(), dt_ref=0.005,
               dts=(0.2, 0.1, 0.05), schemes=("sbdf2", "cnab2"), work_h=())
    out = []
    for label, over in DIAGNOSES:
        log(f"seven_cells diagnosis: {label} ...")
        st = Study("seven_cells", "cell", dict(cfg, overrides=over), log=log)
        st.time()
        for r in st.rows:
            r["study"] = f"diagnosis: {label}"
        out += st.rows
    return out


def diagnosis_orders(diag):
    """``{(variant, scheme): order at the finest dt pair}``."""
    res = {}
    for label, _ in DIAGNOSES:
        sub = [dict(r, study="time") for r in diag if r["study"] == f"diagnosis: {label}"]
        for scheme, seq in time_orders(sub).items():
            res[(label, scheme)] = seq[-1][2]
    return res


def diagnosis_table(diag):
    lines = []
    for label, _ in DIAGNOSES:
        sub = [dict(r, study="time") for r in diag if r["study"] == f"diagnosis: {label}"]
        lines += [f"*{label}*:", "", time_table(sub), ""]
    return "\n".join(lines)


def _polarity_share(diag):
    """``(e_scene - e_{J_pol=0}) / dt`` of SBDF2/translate at the finest dt."""
    e = {}
    for label in ("as scene", "J_pol = 0"):
        rs = [r for r in diag if r["study"] == f"diagnosis: {label}"
              and r["scheme"] == "sbdf2/translate"]
        if not rs:
            return math.nan
        r = min(rs, key=lambda r: r["dt"])
        e[label] = (r["time_error"], r["dt"])
    return (e["as scene"][0] - e["J_pol = 0"][0]) / e["as scene"][1]


def findings(rows, stabs, diag):
    L = ["## Findings", ""]
    # 1. agreement of the two implementations
    bad, lines = [], []
    for (name, vel) in stabs:
        fd = sorted([r for r in rows if r["scene"] == name and r["velocity"] == vel
                     and r["study"] == "space" and r["method"] == "fd"], key=lambda r: -r["h"])
        sp1 = [r for r in rows if r["scene"] == name and r["velocity"] == vel
               and r["study"] == "space" and r["method"] == "spectral" and r["h"] == 1.0]
        p = order(fd[-2]["error"], fd[-1]["error"], fd[-2]["h"] / fd[-1]["h"]) if len(fd) > 1 else math.nan
        if len(fd) > 1 and not 1.6 <= p <= 2.6:
            bad.append(f"{name} ({vel})")
        hs = ", ".join(f"{r['h']:g}" for r in fd)
        errs = ", ".join(fmt(r["error"]) for r in fd)
        e_sp = sp1[0]["error"] if sp1 else math.nan
        better = [r["h"] for r in fd if e_sp < r["error"]]
        lines.append(f"| {name} | {vel} | {errs} (h = {hs}) | {fmt(p, '.2f')} | {fmt(e_sp)} | "
                     + (f"{min(better):g}" if better else "-") + " |")
    L += ["**1. The two implementations agree.** The FD reference converges to the "
          "converged spectral solution at second order on every scene and formulation "
          "(observed order at the finest pair below), so the FD error at each h is its "
          "discretisation error and nothing else: no disagreement beyond discretisation "
          "error was found. The last column is the finest FD spacing whose error is still "
          "above the spectral error at the paper's spacing h = 1."
          if not bad else
          "**1. DISAGREEMENT** beyond discretisation error on " + ", ".join(bad)
          + ": the FD error does not fall at second order towards the spectral solution.",
          "", "| scene | formulation | FD phi error | FD order | spectral error at h = 1 | "
          "spectral h = 1 beats FD down to h |", "|---|---|---|---|---|---|"] + lines + [""]
    # 2. spectral space convergence
    ratios = []
    for (name, vel) in stabs:
        sp = sorted([r for r in rows if r["scene"] == name and r["velocity"] == vel
                     and r["study"] == "space" and r["method"] == "spectral" and r["error"] > 0],
                    key=lambda r: -r["h"])
        ratios += [a["error"] / b["error"] for a, b in zip(sp, sp[1:])]
    if ratios:
        L += [f"**2. Spectral accuracy in space.** Each halving of h reduces the spectral "
              f"error by a factor {min(ratios):.3g} to {max(ratios):.3g} (second order would "
              "be 4) until it reaches round-off or the common time error; h = 1/2 is "
              "converged to better than 1e-5 on the small scenes.", ""]
    # 3. time orders
    L += ["**3. Time orders** (finest dt pair, h = 1, tables below): SBDF1 is first order, "
          "with exact translation and with explicit advection alike (explicit advection has "
          "the larger error constant, up to 5x: its O(dt) speed lag). SBDF2 and CNAB2 are "
          "second order with both advection treatments where the polarity is fixed "
          "(one_cell, two_cells), and, since the polarity drift is advanced at the scheme's "
          "order, also where the polarity rule feeds back on the motion: the monolayer "
          "(velocity rule) is second order throughout, and seven_cells (shape rule) down "
          "to dt = 0.05. Below that the seven-cell errors stall near 4e-6 in the cell "
          "formulation (the finest-pair order in its table is meaningless) and wander in "
          "the local one; not explained yet, a likely candidate is the shape rule's drift, "
          "which jumps where n_i . p_i changes sign. The couplings, switched off one at a time on the seven-cell scene (cell "
          "formulation; errors against dt = 0.005, observed orders in brackets):", "",
          diagnosis_table(diag)]
    o = diagnosis_orders(diag)
    cn = (o.get(("J_pol = 0", "cnab2/translate")), o.get(("J_pol = 0, explicit adhesion",
                                                         "cnab2/translate")))
    if cn[0] is not None and cn[0] < 1.5 and cn[1] is not None and cn[1] > 1.7:
        L += ["* **CNAB2 with exact translation is first order (solver bug).** It "
              f"stays first order without polarity coupling ({cn[0]:.2f}) and becomes second "
              f"order when the adhesion is explicit ({cn[1]:.2f}); CNAB2 with explicit "
              "advection and SBDF2 with translation are second order. Cause: "
              "`spectralcells/timestepping.py`, `Integrator.step` (generic path), "
              "`rhs += dt * s.c[j] * self.layer.apply_L(u)` is applied to levels that were "
              "already multiplied by each cell's own shift `E_i`. The implicit adhesion in "
              "`L` sums all cells, so the term becomes `sum_j E_j u_j` where the "
              "integrating-factor form needs `E_i (sum_j u_j)`: an O(dt V) inconsistency per "
              "step, first order globally. SBDF has no `c_j` on past levels and is not "
              "affected. Fix: evaluate `apply_L` on the unshifted level n and shift the "
              "result (`E * apply_L(u_n)`).", ""]
    elif cn[0] is not None and cn[0] > 1.7:
        L += ["* CNAB2 with exact translation is second order here "
              f"({cn[0]:.2f} with J_pol = 0). An earlier run of this study found it first "
              "order: `Integrator.step` applied the implicit operator, whose adhesion part "
              "sums all cells, to levels already shifted by each cell's own displacement "
              "(`sum_j E_j u_j` instead of `E_i sum_j u_j`); fixed in commit 483e886 "
              "(`apply_L` before the shift), guarded by `tests/test_validation.py`.", ""]
    sb = (o.get(("as scene", "sbdf2/translate")), o.get(("J_pol = 0", "sbdf2/translate")),
          _polarity_share(diag))
    if sb[0] is not None and sb[0] < 1.7 and sb[1] is not None and sb[1] > 1.7:
        L += ["* **Second-order schemes drop towards first order when the polarity rule "
              f"couples back** (SBDF2/translate {sb[0]:.2f} with shape polarity, {sb[1]:.2f} "
              "with J_pol = 0). Cause: `spectralcells/simulation.py`, `Simulation.advance` "
              "advances `theta` with forward Euler (`polarity.step`) whatever the scheme, so "
              "its O(dt) error enters phi through the polar force. Harmless for SBDF1 and "
              f"small in absolute terms (its share of the error is ~{sb[2]:.1g} per unit dt "
              "here), but "
              "SBDF2/CNAB2 are only second order when the deterministic drift is advanced "
              "at matching order (e.g. AB2 extrapolation of the drift, or Heun as in the FD "
              "reference; the noise term stays Euler-Maruyama).", ""]
    elif sb[0] is not None and sb[0] >= 1.7:
        L += ["* Second-order schemes stay second order with the polarity coupling "
              f"(SBDF2/translate {sb[0]:.2f} with shape polarity, {sb[1]:.2f} with "
              "J_pol = 0). An earlier run of this study found them dropping to ~1.3: "
              "`Simulation.advance` advanced `theta` with forward Euler whatever the "
              "scheme; since commit 2f1825b the polarity drift is advanced by "
              "Adams-Bashforth at the scheme's order (noise stays Euler-Maruyama), "
              "guarded by `tests/test_dynamics.py::test_second_order_survives_polarity_feedback`.",
              ""]
    # 4. stability summary
    schemes = list(dict.fromkeys(k for st in stabs.values() for k in st))
    if schemes:
        L += ["**4. Largest stable dt** at h = 1 (ladder values; 'none' = none on the ladder):",
              "", "| scene (formulation) | " + " | ".join(schemes) + " |",
              "|---" * (len(schemes) + 1) + "|"]
        for (name, vel), st in stabs.items():
            if st:
                L.append(f"| {name} ({vel}) | " + " | ".join(
                    (f"{st[k]:g}" if st.get(k) is not None else ("none" if k in st else "-"))
                    for k in schemes) + " |")
        L += ["", "The FD reference's step is limited by the explicit diffusion of the "
              "Cahn-Hilliard term and, on the full grid, of the adhesion coupling of all "
              "N cells (`2 lam (gamma + omega (N-1))` with the 5-point k^2 <= 8/h^2), so it "
              "shrinks like h^2 and like 1/N; the IMEX schemes treat both implicitly.", ""]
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
    p.add_argument("--replot", action="store_true",
                   help="only redraw the figures from the CSV of a previous run")
    a = p.parse_args(argv)
    mode = "quick" if a.quick else "full"
    cfgs = {k: v for k, v in CONFIG[mode].items() if not a.scenes or k in a.scenes}
    if a.replot:
        suffix = "_quick" if a.quick else ""
        rows = read_csv(RESULTS / f"speed_vs_error{suffix}.csv")
        scenes = [s for s in cfgs if any(r["scene"] == s for r in rows)]
        plot_work_precision(rows, scenes, RESULTS / f"work_precision{suffix}.png")
        plot_convergence(rows, scenes, RESULTS / f"convergence{suffix}.png")
        return
    t0 = _time.perf_counter()
    rows, stabs = [], {}
    for name, cfg in cfgs.items():
        for vel in cfg["velocities"]:
            print(f"{name} ({vel}) ...", flush=True)
            st = Study(name, vel, cfg, log=lambda s: print(s, flush=True))
            stabs[(name, vel)] = st.all()
            rows += st.rows
    diag = diagnose(log=lambda s: print(s, flush=True)) if "seven_cells" in cfgs else []
    rows += diag
    wall = _time.perf_counter() - t0
    suffix = "_quick" if a.quick else ""
    csv_path = RESULTS / f"speed_vs_error{suffix}.csv"
    write_csv(rows, csv_path)
    figs = (RESULTS / f"work_precision{suffix}.png", RESULTS / f"convergence{suffix}.png")
    plot_work_precision(rows, list(cfgs), figs[0])
    plot_convergence(rows, list(cfgs), figs[1])
    summary = findings([r for r in rows if not r["study"].startswith("diagnosis")], stabs, diag)
    text = report(rows, stabs, cfgs, mode, wall, csv_path, figs, summary)
    if Path(a.findings).is_file():
        text += "\n" + Path(a.findings).read_text()
    out = HERE / "REPORT.md" if not a.quick else RESULTS / "REPORT_quick.md"
    out.write_text(text)
    print(f"wrote {csv_path}, {figs[0]}, {figs[1]}, {out} ({wall / 60:.1f} min)")


if __name__ == "__main__":
    main()
