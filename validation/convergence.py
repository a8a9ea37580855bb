"""Convergence studies of the spectral solver and the finite-difference reference.

For one scene and velocity formulation, at fixed physics (box, ``R``, ``lam``):

* **space**: the spectral solver at spacings ``h`` (SBDF2, one small ``dt_ref`` for all,
  so the time error is common and cancels) and the FD reference at spacings ``h`` (each
  at a stable ``dt``, whose Heun time error is far below its spatial error). The
  converged solution is the finest spectral run; every run is compared with it after
  Fourier interpolation onto its grid.
* **time**: at the paper's spacing ``h = 1``, each IMEX scheme (and, in the cell
  formulation, advection by exact translation or explicitly) at a ladder of ``dt``,
  compared with the same-``h`` SBDF2 run at ``dt_ref_time`` (default ``dt_ref``): the
  pure time error.
* **stability**: the largest ``dt`` on a ladder at which each scheme (and the FD
  reference) runs the scene's duration without the divergence guard firing
  (``phi`` finite, in ``[-0.5, 1.5]``) and ends within relative L2 error 0.5.

Errors: relative L2 of ``phi`` over all cells at the final time; the largest
centre-of-mass distance over cells and frames, in units of the paper's spacing.

``python validation/convergence.py SCENE [--velocity cell|local] [--quick]`` prints the
tables for one scene; ``speed_vs_error.py`` runs every scene and writes the report.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fd_reference  # noqa: E402
from _common import (com_error, initial_fields, load_scene, order, phi_error,  # noqa: E402
                     run_fd, run_spectral)

# dt ladder: every value divides the scenes' durations (10, 20, 40) into whole steps.
LADDER = (4.0, 2.5, 2.0, 1.25, 1.0, 0.8, 0.5, 0.4, 0.25, 0.2, 0.1, 0.05, 0.04, 0.025,
          0.02, 0.0125, 0.01, 0.005, 0.004, 0.0025)

_SMALL_FULL = dict(levels=(1.0, 0.5, 0.25, 0.125), fd_levels=(1.0, 0.5, 0.25), dt_ref=0.01,
                   dt_ref_time=0.005, dts=(0.4, 0.2, 0.1, 0.05, 0.025), schemes=("sbdf1", "sbdf2", "cnab2"),
                   work_h=(0.5,), work_dts=(0.4, 0.2, 0.1), frames=2, velocities=("cell", "local"),
                   overrides={}, stability=True)
_SMALL_QUICK = dict(_SMALL_FULL, levels=(1.0, 0.5, 0.25), fd_levels=(1.0, 0.5), dt_ref=0.01,
                    dts=(0.4, 0.2, 0.1, 0.05), work_h=(), schemes=("sbdf1", "sbdf2"))

CONFIG = {
    "full": {
        "one_cell": dict(_SMALL_FULL, fd_levels=(1.0, 0.5, 0.25, 0.125)),
        "two_cells": dict(_SMALL_FULL),
        "seven_cells": dict(_SMALL_FULL),
        "monolayer": dict(levels=(1.0, 0.5), fd_levels=(1.0,), dt_ref=0.05,
                          dt_ref_time=0.025, dts=(0.4, 0.2, 0.1), schemes=("sbdf1", "sbdf2", "cnab2"),
                          work_h=(0.5,), work_dts=(0.2,), work_schemes=("sbdf1", "sbdf2"),
                          frames=1, velocities=("cell",),
                          overrides={"time.duration": 10.0}, stability=True),
    },
    "quick": {
        "one_cell": dict(_SMALL_QUICK),
        "two_cells": dict(_SMALL_QUICK, overrides={"time.duration": 20.0}),
        "seven_cells": dict(_SMALL_QUICK, velocities=("cell",)),
        "monolayer": dict(levels=(1.0, 0.5), fd_levels=(1.0,), dt_ref=0.05, dts=(0.4, 0.2, 0.1),
                          schemes=("sbdf1", "sbdf2"), work_h=(), work_dts=(), frames=1,
                          velocities=("cell",), overrides={"time.duration": 4.0},
                          stability=False),
    },
}


class Study:
    """All runs of one scene and velocity formulation, cached by their parameters."""

    def __init__(self, name: str, velocity: str, cfg: dict, log=print):
        self.name, self.velocity, self.cfg, self.log = name, velocity, cfg, log
        self.base = load_scene(name, dict(cfg["overrides"], **{"model.velocity": velocity}))
        self.size = self.base.domain.size
        self._init = {}
        self._runs = {}
        self.rows = []

    # ---- runs -------------------------------------------------------------------------
    def scene(self, h, dt, scheme="sbdf2", advection="auto"):
        T = self.base.time.duration
        return self.base.with_overrides({"domain.spacing": h, "time.dt": dt,
                                         "time.scheme": scheme, "time.output_interval": T,
                                         "numerics.advection": advection})

    def initial(self, scene):
        h = scene.domain.spacing
        if h not in self._init:
            self._init[h] = initial_fields(scene)
        return self._init[h]

    def run(self, method, h, dt, scheme="sbdf2", advection="auto", frames=None):
        key = (method, h, dt, scheme, advection)
        if key not in self._runs:
            s = self.scene(h, dt, scheme if method == "spectral" else "sbdf1", advection)
            frames = frames or self._frames(s)
            phi0, theta0 = self.initial(s)
            r = (run_spectral if method == "spectral" else run_fd)(s, phi0, theta0, frames)
            self._runs[key] = r
            self.log(f"    {self.name}/{self.velocity} {method} {r.scheme} h={h:g} dt={dt:g}: "
                     f"{r.wall:.2f} s{'' if r.stable else ' (diverged)'}")
        return self._runs[key]

    def _frames(self, s):
        f = self.cfg["frames"]
        return f if s.steps % f == 0 else 1

    @property
    def reference(self):
        return self.run("spectral", min(self.cfg["levels"]), self.cfg["dt_ref"])

    def fd_dt(self, h, cap=0.05):
        """The largest ladder ``dt`` below 0.8 of the linear stability bound, and at most
        ``cap`` (0.05: Heun's time error then stays far below the spatial error)."""
        est = 0.8 * fd_reference.stable_dt_estimate(self.scene(h, 0.05))
        return max(d for d in LADDER if d <= min(est, cap))

    def record(self, study, run, ref_same_h=None, **extra):
        ref = self.reference
        row = dict(scene=self.name, velocity=self.velocity, study=study, method=run.method,
                   scheme=run.scheme, h=run.h, dt=run.dt, error=phi_error(run, ref),
                   com_error=com_error(run, ref, self.size), wall_s_per_time=run.wall_per_time,
                   stable=run.stable,
                   fd_dt_bound_h1=fd_reference.stable_dt_estimate(self.scene(1.0, 0.05)),
                   time_error=phi_error(run, ref_same_h) if ref_same_h is not None else math.nan,
                   time_com_error=(com_error(run, ref_same_h, self.size)
                                   if ref_same_h is not None else math.nan))
        row.update(extra)
        self.rows.append(row)
        return row

    # ---- studies ----------------------------------------------------------------------
    def space(self):
        c = self.cfg
        for h in c["levels"]:
            self.record("space", self.run("spectral", h, c["dt_ref"]))
        for h in c["fd_levels"]:
            self.record("space", self.run("fd", h, self.fd_dt(h)))

    def time(self, h=1.0):
        c = self.cfg
        ref_h = self.run("spectral", h, c.get("dt_ref_time", c["dt_ref"]))
        for scheme, adv in self.scheme_variants():
            for dt in c["dts"]:
                self.record("time", self.run("spectral", h, dt, scheme, adv), ref_same_h=ref_h)

    def scheme_variants(self):
        for scheme in self.cfg["schemes"]:
            if self.velocity == "cell":
                yield scheme, "translate"
                yield scheme, "explicit"
            else:
                yield scheme, "explicit"

    def work(self):
        """Extra points for the work-precision diagram: finer spectral grids at larger dt,
        and the FD reference at each h at the largest dt its stability rule allows."""
        c = self.cfg
        for h in c["fd_levels"]:
            fast = self.fd_dt(h, cap=math.inf)
            if fast != self.fd_dt(h):
                self.record("work", self.run("fd", h, fast))
        for h in c["work_h"]:
            for scheme, adv in self.scheme_variants():
                if adv == "explicit" and self.velocity == "cell":
                    continue
                if scheme not in c.get("work_schemes", c["schemes"]):
                    continue
                for dt in c["work_dts"]:
                    self.record("work", self.run("spectral", h, dt, scheme, adv))

    def stability(self, h=1.0):
        """Largest stable ladder dt of each scheme (and the FD reference) at spacing h."""
        out = {}
        variants = [("spectral", s, a) for s, a in self.scheme_variants()] + [("fd", "heun", "auto")]
        T = self.base.time.duration
        for method, scheme, adv in variants:
            found = None
            for dt in LADDER:
                if (T / dt) % 1:
                    continue
                r = self.run(method, h, dt, scheme, adv, frames=1)
                ok = r.stable and phi_error(r, self.reference) < 0.5
                if ok:
                    found = dt
                    self.record("stability", r, largest_stable=True)
                    break
            label = "fd/heun" if method == "fd" else f"{scheme}/{adv}" if self.velocity == "cell" else scheme
            out[label] = found
        return out

    def all(self):
        self.space()
        self.time()
        self.work()
        stab = self.stability() if self.cfg["stability"] else {}
        return stab


# ---------------------------------------------------------------------------------------
# tables

def fmt(x, spec=".2e"):
    if isinstance(x, float) and not math.isfinite(x):
        return "inf" if x == math.inf else "-"
    return format(x, spec)


def space_table(rows):
    lines = ["| method | h | dt | phi error | order | CoM error / h_paper | order |",
             "|---|---|---|---|---|---|---|"]
    for method in ("spectral", "fd"):
        rs = sorted([r for r in rows if r["study"] == "space" and r["method"] == method],
                    key=lambda r: -r["h"])
        for i, r in enumerate(rs):
            o = order(rs[i - 1]["error"], r["error"], rs[i - 1]["h"] / r["h"]) if i else math.nan
            oc = order(rs[i - 1]["com_error"], r["com_error"], rs[i - 1]["h"] / r["h"]) if i else math.nan
            ref = " (reference)" if method == "spectral" and i == len(rs) - 1 else ""
            lines.append(f"| {method}{ref} | {r['h']:g} | {r['dt']:g} | {fmt(r['error'])} | "
                         f"{fmt(o, '.1f')} | {fmt(r['com_error'])} | {fmt(oc, '.1f')} |")
    return "\n".join(lines)


def time_orders(rows):
    """``{scheme: [(dt, time_error, order), ...]}`` of the time study."""
    out = {}
    for scheme in dict.fromkeys(r["scheme"] for r in rows if r["study"] == "time"):
        rs = sorted([r for r in rows if r["study"] == "time" and r["scheme"] == scheme],
                    key=lambda r: -r["dt"])
        seq = []
        for i, r in enumerate(rs):
            o = order(rs[i - 1]["time_error"], r["time_error"], rs[i - 1]["dt"] / r["dt"]) if i else math.nan
            seq.append((r["dt"], r["time_error"], o, r["time_com_error"]))
        out[scheme] = seq
    return out


def time_table(rows):
    orders = time_orders(rows)
    if not orders:
        return ""
    dts = [d for d, *_ in next(iter(orders.values()))]
    head = "| scheme | " + " | ".join(f"dt={d:g}" for d in dts) + " | observed order (finest pair) |"
    lines = [head, "|---" * (len(dts) + 2) + "|"]
    for scheme, seq in orders.items():
        cells = [f"{fmt(e)} ({fmt(o, '.2f')})" if i else fmt(e) for i, (d, e, o, _) in enumerate(seq)]
        lines.append(f"| {scheme} | " + " | ".join(cells) + f" | {fmt(seq[-1][2], '.2f')} |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description="convergence study of one validation scene")
    p.add_argument("scene")
    p.add_argument("--velocity", default="cell", choices=("cell", "local"))
    p.add_argument("--quick", action="store_true")
    a = p.parse_args(argv)
    st = Study(a.scene, a.velocity, CONFIG["quick" if a.quick else "full"][a.scene])
    stab = st.all()
    print(space_table(st.rows))
    print()
    print(time_table(st.rows))
    print()
    print("largest stable dt:", stab)


if __name__ == "__main__":
    main()
