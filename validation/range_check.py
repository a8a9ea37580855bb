"""Is the range check's stop of the rigid zeta = 0.06 runs numerical? Rerun one stopped
run from its last checkpoint at its own step and at smaller ones, and follow the largest
phi of the layer.

    python validation/range_check.py CKPT DT [DT ...] --until T [--label TEXT] [--csv PATH]

``CKPT``: a stopped run's ``*.failed.ckpt.npz`` (``runs/sweeps/alpha_line_zeta0.06.toml``
writes them). Each ``DT`` restarts the checkpoint's state (fields, polarities, the
coupling's velocities, its random stream) with that step, guards off, to ``--until``;
every 10 time units a row: the largest phi of any cell, which cell, that cell's area
``int phi^2 / (pi R^2)``, the bulk value that area gives and its deformation ``|D|``,
the smallest area of the layer, and the leak check's measure (the largest fraction of a
cell's ``int phi^2`` where ``phi < 1/2``, its cell and that cell's area). A numerical blow-up is a step's artefact: a smaller step removes it or delays it
far. Phi that rises with the same path at every step is the model's own field: a cell
squeezed below its area, whose area constraint ``mu (1 - A/pi R^2)`` lifts phi above
the double well's 1 (:func:`spectralcells.terms.bulk_value`; docs/reliability.md, the
range check). Rows go to ``--csv`` (default ``validation/results/range_check.csv``).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import restart, restart_main  # noqa: E402


def follow(ckpt_path: Path, dt: float, until: float, every: float = 10.0):
    """Rows of the restarted run at step ``dt`` (module doc)."""
    from spectralcells.guards import leak_fraction
    from spectralcells.terms import bulk_value

    scene, sim, st = restart(ckpt_path, dt)
    m, R = scene.model, scene.cells.radius
    R2 = np.pi * R ** 2
    h2 = scene.domain.spacing ** 2
    n_every = max(1, int(round(every / dt)))
    rows = []
    t0 = time.perf_counter()
    while True:
        if st.step % n_every == 0:
            phi = sim.cell_grid.irfft2(st.phih)          # (cell, W, W): each window
            pmax = phi.reshape(len(phi), -1).max(axis=1)
            area = h2 * (phi ** 2).reshape(len(phi), -1).sum(axis=1) / R2
            i = int(np.argmax(pmax))
            rates = sim.evaluate(st)
            D = np.hypot(rates.Dxx, rates.Dxy)
            bulk = bulk_value(m.gamma, m.lam, m.mu, R, area[i] * R2)
            leak = leak_fraction(phi, area * R2 / h2)   # sum phi^2, already summed
            j = int(np.argmax(leak))
            rows.append({"dt": dt, "time": f"{st.time:g}", "phi_max": f"{pmax[i]:.5f}",
                         "cell": i, "area_of_that_cell": f"{area[i]:.4f}",
                         "bulk_value_of_that_cell": f"{bulk:.5f}",
                         "D_of_that_cell": f"{D[i]:.3f}", "area_min": f"{area.min():.4f}",
                         "cell_of_area_min": int(np.argmin(area)),
                         "phi_min": f"{phi.min():.5f}", "leak_max": f"{leak[j]:.4f}",
                         "cell_of_leak_max": j, "area_of_leak_cell": f"{area[j]:.4f}"})
            if st.time >= until or not np.isfinite(pmax[i]) or pmax[i] > 3:
                break
        else:
            rates = sim.evaluate(st)
        st = sim.advance(st, rates)
    print(f"dt = {dt:g}: to t = {st.time:g} in {time.perf_counter() - t0:.0f} s, "
          f"largest phi {max(float(r['phi_max']) for r in rows):.4f}", flush=True)
    return rows


def main(argv=None) -> int:
    return restart_main(__doc__, follow, "range_check.csv", argv)


if __name__ == "__main__":
    sys.exit(main())
