"""Do larger windows hold a run that outgrew its windows? Grow a checkpoint's windows to
each of several sizes (as ``--resume --set numerics.window=W`` does:
:func:`spectralcells.checkpoint.grow_windows`), step each for a while with the guards
off, and follow the grid-scale check's measure (a cell's spectrum rising towards the
grid scale), the largest over the cells and over each stretch of ``--every`` steps.

    python validation/grow_check.py CKPT W [W ...] --steps N [--every K] [--csv PATH]

A window the size of the checkpoint's (or 0 for it) continues the checkpoint as it is,
its multistep history kept: the reference. A healthy layer reads below 1; a window
that leaves too narrow a gap to its own periodic image on the box lets the measure
climb (docs/reliability.md, "Windows nearly the size of the box"). Rows go to ``--csv``
(default ``validation/results/grow_check.csv``).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import RESULTS, append_row  # noqa: E402


def follow(ckpt_path: Path, window: float, steps: int, every: int = 2) -> list[dict]:
    """Rows of the checkpoint grown to ``window`` (module doc), one per ``every`` steps."""
    from spectralcells import checkpoint as ck, scene as scene_mod
    from spectralcells.guards import grid_scale_ratio, spectral_shells
    from spectralcells.simulation import Simulation

    saved = ck.load(ckpt_path)
    old = scene_mod.loads(saved.scene_toml).numerics.window
    window = window or old
    scene = scene_mod.loads(saved.scene_toml, {"numerics.window": window})
    sim = Simulation(scene)
    if window != old:
        saved = ck.grow_windows(saved, sim)
    st = saved.state
    shells = spectral_shells(sim.cell_grid)
    rows, g_max, i_max = [], 0.0, -1
    t0 = time.perf_counter()
    for k in range(1, steps + 1):
        st = sim.advance(st, sim.evaluate(st))
        g = grid_scale_ratio(st.phih, shells)
        if g.max() > g_max:
            g_max, i_max = float(g.max()), int(g.argmax())
        if k % every == 0 or k == steps:
            rows.append({"window": f"{window:g}", "from_window": f"{old:g}",
                         "time": f"{st.time:g}", "grid_scale_max": f"{g_max:.3g}",
                         "cell": i_max})
            g_max, i_max = 0.0, -1
    print(f"window {window:g}: to t = {st.time:g} in {time.perf_counter() - t0:.0f} s, "
          f"grid-scale ratio at most {max(float(r['grid_scale_max']) for r in rows):.3g}",
          flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("ckpt")
    p.add_argument("windows", nargs="+", type=float)
    p.add_argument("--steps", type=int, required=True)
    p.add_argument("--every", type=int, default=2, help="steps a row covers")
    p.add_argument("--csv", default=str(RESULTS / "grow_check.csv"))
    a = p.parse_args(argv)
    for w in a.windows:
        for r in follow(Path(a.ckpt), w, a.steps, a.every):
            append_row(a.csv, {"run": Path(a.ckpt).name, **r})
    return 0


if __name__ == "__main__":
    sys.exit(main())
