"""The velocity couplings side by side, from the stability and throughput studies'
CSVs: mean cell speed against ``dt`` on the paper's quarter box (where each run held,
crosses where it failed), and the monolayer's error against ``dt``.

    python validation/plot_coupling.py     # -> validation/results/coupling_dt.png
"""
from __future__ import annotations

import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS  # noqa: E402


def _rows(name):
    with open(RESULTS / name) as fh:
        return list(csv.DictReader(fh))


def main():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    styles = {("sbdf1", "explicit"): ("C0", "--"), ("sbdf1", "implicit"): ("C0", "-"),
              ("sbdf2", "explicit"): ("C1", "--"), ("sbdf2", "implicit"): ("C1", "-")}
    for coupling, name in (("explicit", "stability_quick.csv"),
                           ("implicit", "stability_implicit_quick.csv")):
        rows = [r for r in _rows(name) if r["case"] == "paper"]
        for scheme in ("sbdf1", "sbdf2"):
            rs = [r for r in rows if r["scheme"] == scheme]
            ok = [(float(r["dt"]), float(r["speed_mean"])) for r in rs if r["status"] == "ok"]
            bad = [float(r["dt"]) for r in rs if r["status"] != "ok"]
            c, ls = styles[(scheme, coupling)]
            if ok:
                ax[0].plot(*zip(*ok), ls, color=c, marker="o", ms=3,
                           label=f"{scheme}, {coupling}")
            for dt in bad[:1]:
                ax[0].axvline(dt, color=c, ls=ls, lw=0.8, alpha=0.6)
                ax[0].plot([dt], [ok[-1][1] if ok else 0.07], "x", color=c, ms=8)
    ax[0].set_xlabel("dt")
    ax[0].set_ylabel("mean cell speed (60 time units)")
    ax[0].set_title("paper's parameters, 58 cells: x = first failing dt", fontsize=9)
    ax[0].legend(fontsize=8)

    rows = _rows("throughput.csv")
    fd = next(float(r["error"]) for r in rows if r["method"] == "fd")
    for (scheme, coupling), (c, ls) in styles.items():
        pts = [(float(r["dt"]), float(r["error"])) for r in rows
               if r["method"] == "spectral" and r["scheme"] == scheme
               and r["coupling"] == coupling and r["dtype"] == "float64"
               and float(r["error"]) < 1.0]
        if pts:
            ax[1].plot(*zip(*pts), ls, color=c, marker="o", ms=3, label=f"{scheme}, {coupling}")
    ax[1].axhline(fd, color="k", lw=0.8)
    ax[1].text(0.3, fd * 1.05, "FD reference at its stable dt = 0.05", fontsize=8)
    ax[1].set_xlabel("dt")
    ax[1].set_ylabel("relative L2 error of phi (233 cells, 20 time units)")
    ax[1].set_yscale("log")
    ax[1].set_title("missing points: diverged", fontsize=9)
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    out = RESULTS / "coupling_dt.png"
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
