"""Does the finite-difference grid at h = 1 raise the deformation D? The monolayer test.

The published code (finite differences, h = 1) reads D 20-30 % above ours on the same
protocol. This runs our spectral solver and our finite-difference reference
(``validation/fd_reference.py``: central differences, the 5-point Laplacian, Heun at
dt = 0.05, the same equations) from the same relaxed layer and compares ``D = <|D_i|>``
frame by frame, every frame's D measured the same way (spectral derivatives of the
frame's phi, as ``analysis`` measures the published code's frames; central differences
in a second column, so that the measure itself is not what differs).

The layer: the quarter box (58 cells in 54 x 54, R = 4, the paper's packing, relaxed for
300 time units by the spectral solver), rigid cells, ``alpha = omega = 0.01``, ``J_pol =
0.12``, the velocity rule without polarity noise (the published-code comparison of
runs/RESULTS.md, item 7 of the zeta discrepancy), at
``zeta`` = 0 and 0.005. Both solvers on the whole box. D is intensive, so the quarter
box keeps the FD runs to minutes.

    python runs/fd_deformation.py                 # about 3 min on one core
    python runs/fd_deformation.py --spacing 0.5 --duration 50 --zeta 0 --append  # ~6 min

Writes ``runs/results/fd_deformation.csv`` (one row per solver, h, zeta and frame) and
prints the ratio FD / spectral of D averaged over the second half of the run.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "validation"))

CSV = HERE / "results" / "fd_deformation.csv"


def scene_for(zeta: float, duration: float, solver: str, h: float = 1.0):
    from _common import load_scene

    over = {"domain.size": [54.0, 54.0], "domain.spacing": h, "cells.count": 58,
            "cells.relax": 300.0,
            "model.zeta": zeta, "model.alpha": 0.01, "model.omega": 0.01,
            "model.polarity.mode": "velocity", "model.polarity.J_pol": 0.12,
            "model.polarity.D_pol": 0.0, "time.duration": duration,
            "time.output_interval": 10.0}
    if solver == "fd":   # its stable step at h = 1, and the same diffusive number below
        over.update({"time.dt": 0.05 * h * h})
    else:   # SBDF2 at dt = 0.5 on the whole box: converged to 0.1 % in the statistics
        over.update({"time.dt": 0.5, "time.scheme": "sbdf2"})
    return load_scene("monolayer", over)


def deformation_per_frame(phi_frames, size, how: str) -> np.ndarray:
    """``<|D_i|>`` over cells of each frame, ``D_i = -int (grad phi_i grad phi_i^T -
    tr/2)`` (eq. 9), the gradient spectral or by central differences (h = 1)."""
    out = []
    for phi in phi_frames:
        phi = np.asarray(phi, dtype=np.float64)
        ny, nx = phi.shape[-2:]
        h = size / nx
        if how == "spectral":
            kx = 2 * np.pi * np.fft.rfftfreq(nx, h)
            ky = 2 * np.pi * np.fft.fftfreq(ny, h)
            ph = np.fft.rfft2(phi)
            gx = np.fft.irfft2(1j * kx[None, None, :] * ph, s=(ny, nx))
            gy = np.fft.irfft2(1j * ky[None, :, None] * ph, s=(ny, nx))
        else:
            gx = (np.roll(phi, -1, -1) - np.roll(phi, 1, -1)) / (2 * h)
            gy = (np.roll(phi, -1, -2) - np.roll(phi, 1, -2)) / (2 * h)
        dA = h * h
        Dxx = -0.5 * np.sum(gx * gx - gy * gy, axis=(-2, -1)) * dA
        Dxy = -np.sum(gx * gy, axis=(-2, -1)) * dA
        out.append(float(np.mean(np.hypot(Dxx, Dxy))))
    return np.array(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=200.0)
    p.add_argument("--zeta", type=float, nargs="+", default=[0.0, 0.005])
    p.add_argument("--spacing", type=float, default=1.0,
                   help="the grid spacing h of both solvers (0.5: is the FD excess the "
                        "grid's? it should shrink)")
    p.add_argument("--csv", default=str(CSV))
    p.add_argument("--append", action="store_true", help="add the rows to the CSV")
    a = p.parse_args(argv)

    from _common import initial_fields, run_fd, run_spectral, write_rows

    rows = []
    for zeta in a.zeta:
        runs = {}
        for solver in ("spectral", "fd"):
            sc = scene_for(zeta, a.duration, solver, a.spacing)
            phi0, theta0 = initial_fields(sc)
            frames = int(round(a.duration / 10.0))
            run = (run_spectral if solver == "spectral" else run_fd)(sc, phi0, theta0,
                                                                     frames=frames)
            if not run.stable:
                print(f"zeta = {zeta:g}, {solver}: stopped ({run.note})")
                continue
            runs[solver] = run
            spec = deformation_per_frame(run.phi, sc.domain.size[0], "spectral")
            cent = deformation_per_frame(run.phi, sc.domain.size[0], "central")
            for t, ds, dc in zip(run.times, spec, cent):
                rows.append({"model.zeta": zeta, "solver": solver, "h": a.spacing,
                             "dt": sc.time.dt,
                             "time": round(float(t), 6), "D_spectral": round(ds, 6),
                             "D_central": round(dc, 6), "wall": round(run.wall, 1)})
            print(f"zeta = {zeta:g}, {solver} (dt {sc.time.dt:g}): D {spec[0]:.3f} -> "
                  f"{spec[-1]:.3f}, {run.wall:.0f} s")
        if len(runs) == 2:
            half = [r for r in rows if r["model.zeta"] == zeta and r["h"] == a.spacing
                    and r["time"] >= a.duration / 2]
            mean = {s: np.mean([r["D_spectral"] for r in half if r["solver"] == s])
                    for s in runs}
            print(f"zeta = {zeta:g}: D over the second half, FD / spectral = "
                  f"{mean['fd'] / mean['spectral']:.3f} ({mean['fd']:.3f} / "
                  f"{mean['spectral']:.3f})")
    if a.append and Path(a.csv).is_file():
        import csv

        with open(a.csv, newline="") as fh:
            rows = [r for r in csv.DictReader(fh)] + rows
    write_rows(a.csv, rows, lineterminator="\n")
    print(f"wrote {a.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
