"""Same output before and after a refactor: the shipped and validation scenes, a few
steps each, compared to round-off against a reference written at another commit.

Every case runs one scene file (``runs/quickstart.toml``, ``runs/paper.toml`` and
``validation/scenes/*.toml``) from its initial state (a short passive relaxation for the
random layers) for a few steps in float64, on the whole box and on windows, with SBDF1
and SBDF2, in both formulations (``model.velocity = "cell"`` and ``"local"``), plus a
few variants on the quickstart that take the other branches of the step (CNAB2, the
numerics options validation compares, the NumPy kernels, the accuracy guard's doubled
step). It records the final fields on the box, the cell velocities and, on windows,
the origins.

    # on the tree before the change (e.g. a worktree of the old commit on PYTHONPATH)
    PYTHONPATH=OLD python validation/refactor_identity.py --write-reference REF.npz
    # on the tree after it
    PYTHONPATH=NEW python validation/refactor_identity.py --check REF.npz --csv OUT.csv

``--check`` prints, per case and array, the relative max difference
``max|a - b| / max|b|`` and exits 1 when one exceeds ``--rtol`` (1e-12). With
``--envelope`` a case beyond it is run again from its initial state times ``1 + p``
(``p`` = 1e-15, -1e-15, 3e-15) on the same tree, and passes when its difference is
within ten times the largest change that gives (its round-off envelope): the cases that amplify round-off (the box's explicit adhesion at
the quickstart's step, an unstable mode there; the velocity of a lone cell at rest,
zero to round-off) can be held to 1e-12 only bit for bit. The reference
keeps the fields at 2048 fixed points per case (small enough to commit);
``--full PATH`` writes a second reference with the whole fields, which ``--check``
compares in full. Runs only the scene files and the public API (``Simulation``,
``initial_state``, ``StepDoubling``), so the same script runs on both trees. About a
minute on one core.

``validation/results/refactor_identity_ref.npz`` is the reference of the tree before
the IMEX step was made one (commit cc27c40, before ``numerics.stabiliser``);
``refactor_identity_ref_stabiliser.npz`` that of the stabiliser cases on the two step
paths that first had it (commit 0248527, ``--only stabiliser``);
``refactor_identity.csv`` and ``refactor_identity_stabiliser.csv`` beside them the
comparisons of the tree after.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 2048
# steps per case: the paper scene a few dozen (the brief's shortened protocol), the rest a few
STEPS = {"paper": 24, "quickstart": 24}
STEPS_DEFAULT = 8
WINDOW = 32.0


def scene_files():
    return [ROOT / "runs" / "quickstart.toml", ROOT / "runs" / "paper.toml"] + \
        sorted((ROOT / "validation" / "scenes").glob("*.toml"))


def cases():
    """``(name, path, overrides, env, extra)`` of every case; ``extra``: ``"doubling"``
    to record the accuracy guard's estimate too."""
    out = []
    for path in scene_files():
        stem = path.stem
        for velocity in ("cell", "local"):
            for scheme in ("sbdf1", "sbdf2"):
                for geom in ("box", "windows"):
                    out.append((f"{stem}/{velocity}/{scheme}/{geom}", path,
                                {"model.velocity": velocity, "time.scheme": scheme,
                                 "geometry": geom}, {}, None))
    q = ROOT / "runs" / "quickstart.toml"
    variants = [
        ("cnab2", {"time.scheme": "cnab2"}, {}),
        ("advection-explicit", {"numerics.advection": "explicit"}, {}),
        ("advection-explicit-sbdf2", {"numerics.advection": "explicit",
                                      "time.scheme": "sbdf2"}, {}),
        ("coupling-explicit", {"numerics.coupling": "explicit"}, {}),
        ("adhesion-explicit", {"numerics.adhesion": "explicit"}, {}),
        ("numpy-sbdf1", {}, {"SPECTRALCELLS_KERNELS": "numpy"}),
        ("numpy-sbdf2", {"time.scheme": "sbdf2"}, {"SPECTRALCELLS_KERNELS": "numpy"}),
        ("numpy-cnab2", {"time.scheme": "cnab2"}, {"SPECTRALCELLS_KERNELS": "numpy"}),
        ("numpy-local-sbdf2", {"time.scheme": "sbdf2", "model.velocity": "local"},
         {"SPECTRALCELLS_KERNELS": "numpy"}),
    ]
    if has_stabiliser():
        S = {"numerics.stabiliser": 0.5}
        variants += [
            ("stabiliser-sbdf1", dict(S), {}),
            ("stabiliser-sbdf2", dict(S, **{"time.scheme": "sbdf2"}), {}),
            ("stabiliser-cnab2", dict(S, **{"time.scheme": "cnab2"}), {}),
            ("stabiliser-local-sbdf2", dict(S, **{"time.scheme": "sbdf2",
                                                  "model.velocity": "local"}), {}),
            ("stabiliser-numpy-sbdf2", dict(S, **{"time.scheme": "sbdf2"}),
             {"SPECTRALCELLS_KERNELS": "numpy"}),
            ("stabiliser-numpy-cnab2", dict(S, **{"time.scheme": "cnab2"}),
             {"SPECTRALCELLS_KERNELS": "numpy"}),
        ]
    for geom in ("box", "windows"):
        for name, ov, env in variants:
            if geom == "windows" and "numerics.adhesion" in ov:
                continue   # windows always treat adhesion explicitly
            out.append((f"quickstart/variant/{name}/{geom}", q, dict(ov, geometry=geom),
                        env, None))
        for scheme in ("sbdf1", "sbdf2"):
            out.append((f"quickstart/doubling/{scheme}/{geom}", q,
                        {"time.scheme": scheme, "geometry": geom}, {}, "doubling"))
    return out


def has_stabiliser() -> bool:
    """Whether the tree on the path has ``numerics.stabiliser`` (trees before it run
    the other cases)."""
    from dataclasses import fields

    from spectralcells.scene import Numerics

    return "stabiliser" in {f.name for f in fields(Numerics)}


@contextlib.contextmanager
def environ(env):
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def build_scene(path, overrides):
    from spectralcells import scene as scene_mod

    base = scene_mod.load(path)
    ov = {k: v for k, v in overrides.items() if k != "geometry"}
    dt = base.time.dt
    ov.update({"numerics.dtype": "float64", "numerics.threads": 1,
               "numerics.planner": "estimate", "numerics.wisdom": False})
    if base.cells.init == "random":
        ov["cells.relax"] = 2 * dt          # the relaxation's passive steps, shortened
    if overrides.get("geometry") == "windows":
        L = min(base.domain.size)
        ov["numerics.window"] = min(WINDOW, L)
    return base.with_overrides(ov)


def run_case(path, overrides, env, extra, perturb=0.0):
    """``{array name: array}`` at the end of the case; ``perturb``: the initial spectra
    multiplied by ``1 + perturb`` (:func:`envelope`)."""
    from spectralcells.simulation import initial_state

    with environ(env):
        scene = build_scene(path, overrides)
        steps = STEPS.get(Path(path).stem, STEPS_DEFAULT)
        sim, state = initial_state(scene)
        if perturb:
            state.phih *= 1.0 + perturb
        doubling = None
        if extra == "doubling":
            from spectralcells.accuracy import StepDoubling

            doubling = StepDoubling(sim)
            est = []
        for _ in range(steps):
            if doubling is not None and doubling.ready(state):
                est.append(doubling.measure(state))
            state = sim.run(state, 1)
        rates = sim.evaluate(state)
        out = {"phi": np.asarray(sim.phi_on_box(state), np.float64),
               "vel_x": np.asarray(rates.vcx, np.float64),
               "vel_y": np.asarray(rates.vcy, np.float64),
               "theta": np.asarray(state.theta, np.float64)}
        if state.origin is not None:
            out["origin"] = np.asarray(state.origin, np.float64)
        if doubling is not None:
            out["step_error"] = np.asarray(est, np.float64)
    return out


def sample_index(shape, name):
    """Fixed points of a field of ``shape`` (the same for both trees)."""
    seed = sum(name.encode()) + 7919 * len(name)
    size = int(np.prod(shape))
    return np.random.default_rng(seed).choice(size, min(SAMPLES, size), replace=False)


def reduce(name, arrays, full: bool):
    """The arrays stored in a reference: ``phi`` at :func:`sample_index` (and whole with
    ``full``), per-cell ``sum phi`` and ``sum phi^2``, the rest as they are."""
    out = {}
    for key, a in arrays.items():
        if key == "phi":
            idx = sample_index(a.shape, name)
            out["phi_sample"] = a.reshape(-1)[idx]
            out["phi_sum"] = a.sum(axis=(1, 2))
            out["phi2_sum"] = (a * a).sum(axis=(1, 2))
            if full:
                out["phi"] = a
        else:
            out[key] = a
    return out


PERTURBATIONS = (1e-15, -1e-15, 3e-15)


def envelope(case, arrays):
    """The case's own round-off envelope on the tree that runs it: ``{array: max over
    the PERTURBATIONS p of rel_max(perturbed, arrays)}`` with the initial state
    multiplied by ``1 + p`` (round-off changes of the input). A well-conditioned case stays at ~1e-15; a case
    that amplifies round-off (an unstable mode, a quantity that is zero to round-off,
    such as the velocity of a cell at rest) shows how far any round-off change of the
    step carries, which is then the meaningful tolerance (``--envelope``)."""
    name, path, ov, env, extra = case
    red = reduce(name, arrays, False)
    out = {k: 0.0 for k in red}
    for p in PERTURBATIONS:
        got = reduce(name, run_case(path, ov, env, extra, perturb=p), False)
        out = {k: max(out[k], rel_max(got[k], red[k])) for k in red}
    return out


def rel_max(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        return np.inf
    scale = np.abs(b).max(initial=0.0)
    d = np.abs(a - b).max(initial=0.0)
    return float(d / scale) if scale > 0 else float(d)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write-reference", metavar="REF.npz")
    g.add_argument("--check", metavar="REF.npz")
    p.add_argument("--full", metavar="PATH", help="with --write-reference: also write the "
                   "whole fields to PATH (not for committing)")
    p.add_argument("--csv", metavar="PATH", help="with --check: the comparison as CSV")
    p.add_argument("--rtol", type=float, default=1e-12)
    p.add_argument("--only", help="run the cases whose name contains this string")
    p.add_argument("--envelope", action="store_true",
                   help="with --check: a case beyond --rtol passes when within ten times "
                   "its own round-off envelope (:func:`envelope`), reported beside it")
    args = p.parse_args(argv)

    import spectralcells

    print(f"spectralcells from {Path(spectralcells.__file__).parent}", flush=True)
    todo = [c for c in cases() if not args.only or args.only in c[0]]
    results = {}
    t0 = time.perf_counter()
    for name, path, ov, env, extra in todo:
        t = time.perf_counter()
        results[name] = run_case(path, ov, env, extra)
        print(f"{name}: {time.perf_counter() - t:.1f} s", flush=True)
    print(f"{len(todo)} cases in {time.perf_counter() - t0:.0f} s", flush=True)

    if args.write_reference:
        flat = {f"{n}|{k}": v for n, arrs in results.items()
                for k, v in reduce(n, arrs, False).items()}
        np.savez_compressed(args.write_reference, **flat)
        if args.full:
            np.savez_compressed(args.full, **{f"{n}|{k}": v for n, arrs in results.items()
                                              for k, v in reduce(n, arrs, True).items()})
        print(f"wrote {args.write_reference}")
        return 0

    ref = np.load(args.check)
    rows, worst, worst_beyond = [], 0.0, 0.0
    by_name = {c[0]: c for c in todo}
    for name, arrs in results.items():
        red = reduce(name, arrs, True)
        diffs = {key: rel_max(a, ref[f"{name}|{key}"]) for key, a in red.items()
                 if f"{name}|{key}" in ref}
        env = {}
        if args.envelope and max(diffs.values(), default=0.0) > args.rtol:
            env = envelope(by_name[name], arrs)
        for key, r in diffs.items():
            worst = max(worst, r)
            e = env.get(key)
            ok = r <= args.rtol or (e is not None and r <= 10 * e)
            if not ok:
                worst_beyond = max(worst_beyond, r)
            rows.append({"case": name, "array": key, "rel_max_diff": f"{r:.3e}",
                         "envelope": "" if e is None else f"{e:.3e}"})
            flag = "" if ok else "  FAIL"
            note = "" if e is None else f"  (envelope {e:.3e})"
            print(f"{name:50s} {key:11s} {r:.3e}{note}{flag}")
        missing = [k for k in ref.files if k.startswith(name + "|")
                   and k.split("|", 1)[1] not in red]
        for k in missing:
            rows.append({"case": name, "array": k.split("|", 1)[1], "rel_max_diff": "missing",
                         "envelope": ""})
            worst = worst_beyond = np.inf
            print(f"{name:50s} {k.split('|', 1)[1]:11s} missing  FAIL")
    unseen = {k.split("|", 1)[0] for k in ref.files} - set(results)
    if unseen and not args.only:
        print(f"cases in the reference that did not run: {sorted(unseen)}")
        worst = worst_beyond = np.inf
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=["case", "array", "rel_max_diff", "envelope"])
            w.writeheader()
            w.writerows(rows)
    print(f"worst relative max difference {worst:.3e} (tolerance {args.rtol:g})")
    if args.envelope:
        print(f"worst beyond both the tolerance and ten times its case's envelope: "
              f"{worst_beyond:.3e}")
        return 0 if worst_beyond == 0.0 else 1
    return 0 if worst <= args.rtol else 1


if __name__ == "__main__":
    sys.exit(main())
