"""Which guard stops one point of a sweep, and when: a short run of the point with
overrides, its stop (or its end) appended to runs/results/guard_check.csv.

    .venv/bin/python runs/guard_check.py SWEEP --point KEY=VALUE ... [--set KEY=VALUE ...]
                                         [--duration T]

``SWEEP``: a sweep file (``runs/sweeps/NAME.toml``); ``--point`` picks its grid point
(``seed=1 model.zeta=0.06 model.polarity.mode=shape``), ``--set`` changes the numerics
(``time.dt=0.25``), ``--duration`` shortens the run (default 1000 time units after the
relaxation). The dynamics up to the stop are those of the sweep's own run: a seeded
run repeats bit for bit, and the duration changes nothing before its end. The guard's
message says what the stop may mean; a smaller ``time.dt`` that stops alike says the
state is the model's own, not the step's.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))


def main(argv=None) -> int:
    from spectralcells import scene as sc
    from spectralcells import sweep as sw
    from spectralcells.guards import SimulationDiverged
    from spectralcells.runner import run_scene
    from _common import append_row

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("sweep")
    p.add_argument("--point", nargs="+", default=[], metavar="KEY=VALUE")
    p.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE")
    p.add_argument("--duration", type=float, default=1000.0)
    p.add_argument("--csv", default=str(ROOT / "runs" / "results" / "guard_check.csv"))
    a = p.parse_args(argv)
    s = sw.load(Path(a.sweep))
    point = dict(sc.parse_override(kv) for kv in a.point)
    sets = dict(sc.parse_override(kv) for kv in a.set)
    # the sweep's own overrides of the point ([set], its [[where]], the point), then ours
    over = {**s.overrides(point), **sets, "time.duration": a.duration}
    label = "_".join(f"{k.split('.')[-1]}{v}" for k, v in {**point, **sets}.items())
    scene = sc.loads(s.base_toml, over, name=f"guard_check_{label}")
    out = ROOT / "out" / "guard_check" / f"{s.name}_{label}.nc"
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    row = {"sweep": s.name, "point": " ".join(a.point), "set": " ".join(a.set),
           "duration": f"{a.duration:g}"}
    try:
        state = run_scene(scene, out, force=True, progress=False, png=False, quiet=True)
        row.update(check="", time=f"{state.time:g}", message="ran to the end")
    except SimulationDiverged as e:
        row.update(check=e.check, time=f"{e.time:g}", message=str(e).split(": ")[1])
    row["wall"] = f"{time.perf_counter() - t0:.0f}"
    append_row(a.csv, row)
    print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
