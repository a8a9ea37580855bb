"""Is a spike check's stop numerical? Rerun a stopped run from its checkpoint at several
steps with the guards off and follow, every 10 time units, the largest one-step change
of a cell's velocity in units of the median cell speed (the spike check's measure), the
largest cell speed, the smallest cell area and the largest grid-scale ratio (the
grid-scale check's measure: a spectrum rising towards the grid scale).

    python validation/spike_check.py CKPT DT [DT ...] --until T [--label TEXT] [--csv PATH]

``CKPT``: a stopped run's ``*.failed.ckpt.npz`` (or any checkpoint). A step's
instability (explicit advection past its stable step) grows the measure as the step
grows and leaves it small at a smaller step; a measure that stays the same at every
step is the model's own fast motion (a squeezed cell's centre of mass). Rows go to
``--csv`` (default ``validation/results/spike_check.csv``).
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
    from spectralcells.guards import (SPIKE_FLOOR, grid_scale_ratio, spectral_shells,
                                      velocity_spike)

    scene, sim, st = restart(ckpt_path, dt)
    t_start = st.time                # no step before it to measure a spike against
    R2 = np.pi * scene.cells.radius ** 2
    floor = SPIKE_FLOOR * scene.model.lam / dt
    n_every = max(1, int(round(every / dt)))
    shells = spectral_shells(sim.cell_grid)
    rows, prev = [], None
    q_max, i_max, v_max, a_min, g_max = 0.0, -1, 0.0, np.inf, 0.0
    t0 = time.perf_counter()
    while True:
        rates = sim.evaluate(st)
        vx, vy = np.asarray(rates.vcx), np.asarray(rates.vcy)
        if prev is not None:
            q = velocity_spike(vx, vy, prev[0], prev[1], floor)
            i = int(np.argmax(q))
            if q[i] > q_max:
                q_max, i_max = float(q[i]), i
        v_max = max(v_max, float(np.hypot(vx, vy).max()))
        a_min = min(a_min, float(np.min(rates.area)) / R2)
        g_max = max(g_max, float(grid_scale_ratio(st.phih, shells).max()))
        prev = (vx.copy(), vy.copy())
        if st.step % n_every == 0 and st.time > t_start:
            rows.append({"dt": dt, "time": f"{st.time:g}", "spike_max": f"{q_max:.4g}",
                         "cell_of_spike_max": i_max, "speed_max": f"{v_max:.4g}",
                         "speed_median": f"{float(np.median(np.hypot(vx, vy))):.6g}",
                         "area_min": f"{a_min:.4f}", "grid_scale_max": f"{g_max:.3g}"})
            q_max, i_max, v_max, a_min, g_max = 0.0, -1, 0.0, np.inf, 0.0
            if st.time >= until or not np.isfinite(vx).all():
                break
        st = sim.advance(st, rates)
    print(f"dt = {dt:g}: to t = {st.time:g} in {time.perf_counter() - t0:.0f} s, largest "
          f"spike {max(float(r['spike_max']) for r in rows):.4g} times the median speed",
          flush=True)
    return rows


def main(argv=None) -> int:
    return restart_main(__doc__, follow, "spike_check.csv", argv)


if __name__ == "__main__":
    sys.exit(main())
