"""Why windows of 32 and the whole box differ at one point of the rigid zeta line.

    .venv/bin/python runs/window_check.py SCHEME DT [SEED]   # one variant, appended to the CSV

The whole-box check (runs/sweeps/zeta_line_box.toml) at zeta = 0.005 found windows of 32
(SBDF1, dt = 1) above the box by more than their seeds' spread. Two candidates: the
geometry itself (windows drop the faint adhesion imprint of far cells) and the
first-order error of the windows' adhesion stabiliser at dt = 1 (docs/numerics.md, per-
cell windows). This reruns the windows' point (seed 1, the paper's protocol) with a
smaller step or the second-order scheme: if the observables move to the box's, the step
is the cause. Rows go to runs/results/window_check.csv.
"""
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))


def main(argv):
    from spectralcells import analysis as an, sweep as sw
    from spectralcells import scene as sc
    from spectralcells.runner import run_scene
    from _common import append_row

    scheme, dt = argv[0], float(argv[1])
    seed = int(argv[2]) if len(argv) > 2 else 1
    s = sw.load(ROOT / "runs" / "sweeps" / "zeta_line.toml")
    over = {**s.set, "seed": seed, "model.zeta": 0.005, "model.polarity.mode": "shape",
            "time.scheme": scheme, "time.dt": dt}
    scene = sc.loads(s.base_toml, over, name=f"window_check_{scheme}_{dt:g}_{seed}")
    out = ROOT / "out" / "window_check" / f"{scheme}_{dt:g}_seed{seed}.nc"
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    run_scene(scene, out, force=True, progress=False, png=False, quiet=True)
    r = an.summary(out, t_min=s.t_min)
    row = {"geometry": "windows 32", "time.scheme": scheme, "time.dt": dt, "model.zeta": 0.005,
           "seed": seed, **{k: f"{r[k]:.6g}" for k in ("rearrangement_rate", "deformation",
                                                   "speed", "vicsek")},
           "wall": f"{time.perf_counter() - t0:.1f}"}
    append_row(ROOT / "runs" / "results" / "window_check.csv", row)
    print(row)


if __name__ == "__main__":
    main(sys.argv[1:])
