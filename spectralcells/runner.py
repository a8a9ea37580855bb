"""``spectralcells run``: a scene file in, a netCDF dataset (and a PNG snapshot) out."""
from __future__ import annotations

import sys
import time as _time
from pathlib import Path

from . import scene as scene_mod
from .scene import SceneError


def output_path(scene, out: str | None) -> Path:
    if out:
        return Path(out)
    if scene.output.path:
        return Path(scene.output.path)
    return Path("out") / f"{scene.name}.nc"


def run_scene(scene, out, force: bool = False, progress: bool = True, png: bool = True,
              quiet: bool = False):
    """Run ``scene`` and write ``out``; returns the final :class:`State`.

    Refuses to overwrite an existing ``out`` unless ``force``."""
    from .observers import DivergenceGuard, NetCDFWriter, ProgressBar
    from .simulation import Simulation, initial_state

    out = Path(out)
    if out.exists() and not force:
        raise SceneError(f"output {str(out)!r} exists: pass --force to overwrite it")
    t0 = _time.perf_counter()
    sim = Simulation(scene)
    relax_obs = [ProgressBar(desc="relax", every=10)] if progress else []
    relax_obs.append(DivergenceGuard(every=20))
    sim, state = initial_state(scene, sim, relax_observers=relax_obs)
    observers = [NetCDFWriter(out, scene, every=scene.output_every),
                 DivergenceGuard(every=min(20, scene.output_every))]
    if progress:
        observers.append(ProgressBar(desc="run", every=10))
    state = sim.run(state, scene.steps, observers)
    wall = _time.perf_counter() - t0
    if not quiet:
        print(f"wrote {out} ({scene.steps} steps of dt = {scene.time.dt:g}, "
              f"{scene.cells.count} cells on {sim.grid.nx}x{sim.grid.ny}, {wall:.1f} s)")
    if png and scene.output.fields:
        try:
            from .plotting import snapshot
        except ImportError:
            return state
        pic = out.with_suffix(".png")
        snapshot(out, pic)
        if not quiet:
            print(f"wrote {pic}")
    return state


def _cmd(args) -> int:
    from .observers import SimulationDiverged

    scene = scene_mod.load(args.scene, args.set)
    out = output_path(scene, args.out)
    try:
        run_scene(scene, out, force=args.force, progress=not args.no_progress,
                  png=not args.no_png)
    except SimulationDiverged as exc:
        sys.stderr.write(f"spectralcells: run stopped: {exc}\n")
        return 1
    return 0


def add_parser(sub):
    p = sub.add_parser("run", help="run a scene", description="Run a scene file.")
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("--out", help="output netCDF path (default: output.path or out/NAME.nc)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a scene parameter, e.g. --set model.alpha=0.1")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-png", action="store_true", help="no PNG snapshot")
    p.set_defaults(func=_cmd)
