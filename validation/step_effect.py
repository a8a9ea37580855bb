"""How much the step moves a run's observables: restart a run's checkpoint at another
step and record the stretch that follows as the run records it (the neighbour graph,
the per-cell series), so that the stretch's rate, D, V and V_a read against the run's
own over the same stretch (``runs/stretch_rows.py`` reads both files).

    python validation/step_effect.py CKPT DT --until T --out PATH.nc

``CKPT``: any checkpoint of the run (a sweep's ``*.part.ckpt.npz``, copied while the
run goes on: it is rewritten at each checkpoint). Both branches start from the same
state, so they differ by the step and by the chaos that any difference grows into:
over a stretch of many correlation times the second is sampling noise, which the
stretch's halves measure. The restart's first step is SBDF1's (a multistep history
belongs to its old step); the guards are off, as in ``spike_check.py``, so that a
transient the guards would stop at this step (the point of comparing steps) is
recorded and not cut short.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import restart  # noqa: E402


def branch(ckpt: Path, dt: float, until: float, out: Path, progress: bool = True):
    """Run ``ckpt``'s state at step ``dt`` to time ``until``, written to ``out``."""
    from spectralcells.observers import NetCDFWriter, ProgressBar

    scene, sim, st = restart(ckpt, dt)
    if until <= st.time:
        raise SystemExit(f"--until {until:g} must be after the checkpoint's t = {st.time:g}")
    steps = int(round((until - st.time) / dt))
    writer = NetCDFWriter(out, scene, every=scene.output_every, mode="w",
                          history=f"validation/step_effect.py {ckpt} {dt:g} --until "
                                  f"{until:g}: restarted at t = {st.time:g}")
    observers = [writer] + ([ProgressBar(desc=f"dt = {dt:g}", every=10)] if progress else [])
    return sim.run(st, steps, observers)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("ckpt", type=Path)
    p.add_argument("dt", type=float)
    p.add_argument("--until", type=float, required=True, help="time to run to")
    p.add_argument("--out", type=Path, required=True, help="the branch's netCDF file")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    if a.out.exists():
        raise SystemExit(f"{a.out} exists: give another --out or remove it")
    st = branch(a.ckpt, a.dt, a.until, a.out, progress=not a.no_progress)
    print(f"wrote {a.out} (t = {st.time:g})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
