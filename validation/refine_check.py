"""Is a stopped run's event resolved by the grid? Restart a checkpoint, run it to
``--from`` on its own grid, then continue that state both on its own grid and on a grid
of half the spacing (the state's spectra zero-padded: the same band-limited fields), and
follow, every 2 time units, the range of ``phi``, the smallest cell area and the
sub-steps taken (``time.max_displacement``).

    python validation/refine_check.py CKPT --from T0 --until T [--label TEXT] [--csv PATH]

An event that the finer grid repeats (a cell squeezed, ``phi`` undershooting) is the
model's; one that it does not is the coarse grid's: an interface steeper than the grid
resolves. Both continuations restart the multistep history at ``T0`` (their first step
is SBDF1's), so they differ only by the grid. Rows go to ``--csv`` (default
``validation/results/refine_check.csv``).
"""
from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS, append_row, restart  # noqa: E402


def refined(phih, factor: int = 2):
    """The half spectra ``(cell, ny, nkx)`` of the same band-limited fields on a grid
    ``factor`` times as fine per axis: the modes copied to their wavenumbers (the
    Nyquist ones are zero in the solver), the rest zero, times ``factor^2`` (the
    unnormalised forward transform sums over ``factor^2`` times the points)."""
    n, ny, nk = phih.shape
    nx = 2 * (nk - 1)
    out = np.zeros((n, factor * ny, factor * nx // 2 + 1), phih.dtype)
    h = ny // 2
    out[:, :h, :nk - 1] = phih[:, :h, :nk - 1]
    out[:, -(ny - h - 1):, :nk - 1] = phih[:, h + 1:, :nk - 1]
    return out * factor ** 2


def follow(ckpt_path: Path, t_from: float, until: float, every: float = 2.0):
    """Rows of both continuations (module doc)."""
    from spectralcells import scene as scene_mod
    from spectralcells.simulation import Simulation

    scene, sim, st = restart(ckpt_path, None)
    while st.time < t_from - 1e-9:
        st = sim.advance(st, sim.evaluate(st))
    h = scene.domain.spacing
    R2 = np.pi * scene.cells.radius ** 2
    rows = []
    for spacing in (h, h / 2):
        fine = scene_mod.loads(scene_mod.to_toml(scene), {"domain.spacing": spacing})
        s2 = Simulation(fine)
        x = copy.deepcopy(st)
        if spacing != h:
            x.phih = refined(st.phih).astype(x.phih.dtype)
        x.history.levels, x.theta_drift = [], None
        n_every = max(1, int(round(every / fine.time.dt)))
        lo, hi, a_min, seen = np.inf, -np.inf, np.inf, 0
        t0 = time.perf_counter()
        while True:
            r = s2.evaluate(x)
            phi = np.asarray(r.phi)
            lo, hi = min(lo, float(phi.min())), max(hi, float(phi.max()))
            a_min = min(a_min, float(np.min(r.area)) / R2)
            done = x.time >= until - 1e-9 or not np.isfinite(phi).all()
            if x.step % n_every == 0 and (x.time > t_from or done):
                extra = s2.substeps["extra"]
                rows.append({"spacing": f"{spacing:g}", "time": f"{x.time:g}",
                             "phi_min": f"{lo:.4f}", "phi_max": f"{hi:.4f}",
                             "area_min": f"{a_min:.4f}", "substeps": extra - seen})
                lo, hi, a_min, seen = np.inf, -np.inf, np.inf, extra
            if done:
                break
            x = s2.advance(x, r)
        got = [r for r in rows if r["spacing"] == f"{spacing:g}"]
        print(f"h = {spacing:g}: t = {t_from:g}-{x.time:g} in {time.perf_counter() - t0:.0f} s, "
              f"phi in [{min(float(r['phi_min']) for r in got):.3f}, "
              f"{max(float(r['phi_max']) for r in got):.3f}], smallest cell "
              f"{min(float(r['area_min']) for r in got):.3f} pi R^2", flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("ckpt")
    p.add_argument("--from", dest="t_from", type=float, required=True,
                   help="time at which the two grids part")
    p.add_argument("--until", type=float, required=True, help="time to run to")
    p.add_argument("--csv", default=str(RESULTS / "refine_check.csv"))
    p.add_argument("--label", default="", help="a run label for the CSV's first column")
    a = p.parse_args(argv)
    for r in follow(Path(a.ckpt), a.t_from, a.until):
        append_row(a.csv, {"run": a.label or Path(a.ckpt).name, **r})
    return 0


if __name__ == "__main__":
    sys.exit(main())
