"""The scheme's stabiliser (``numerics.stabiliser``): consistent, of the scheme's order,
stable where the plain scheme is not, the same on the fused and the NumPy paths."""
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_close, make_scene
from spectralcells.backend import NumpyBackend
from spectralcells.scene import SceneError
from spectralcells.timestepping import History, Integrator, get_scheme

ROOT = Path(__file__).resolve().parents[1]


class StiffMode:
    """``du/dt = -K (u - c)``, all explicit (``L = 0``): the model of a stiff explicit
    term such as the area constraint, as a layer of the integrator (the operations
    :class:`spectralcells.model.CellLayer` provides: ``apply_L``, ``translation``,
    ``implicit_operator``, a backend)."""

    class _Scalar:                    # a "grid" of one mode, without a Nyquist mode
        @staticmethod
        def drop_nyquist(f):
            return f

    ops = NumpyBackend(grid=_Scalar())

    def __init__(self, K, c=0.0):
        self.K, self.c = K, c

    def apply_L(self, uh):
        return np.zeros_like(uh)

    def translation(self, levels, order, dt, ratio=1.0):
        return None                   # nothing moves

    def implicit_operator(self, a0, c0dt):
        return a0, None               # L = 0: the solve divides by a0

    def rates(self, u):
        class R:
            Nh = -self.K * (u - self.c)
            vx = vy = None
        return R


def integrate(scheme, K, dt, steps, S, u0=1.0, c=0.0):
    layer = StiffMode(K, c)
    integ = Integrator(get_scheme(scheme), layer, dt, stabiliser=S)
    u, hist = np.array([u0]), History()
    for _ in range(steps):
        u = integ.step(hist, u, layer.rates(u))
    return float(u[0])


@pytest.mark.parametrize("scheme", ["sbdf1", "sbdf2"])
def test_stabiliser_damps_a_stiff_explicit_mode_the_plain_scheme_amplifies(scheme):
    K, dt = 1.0, 3.0          # dt K = 3: beyond forward Euler's 2 and SBDF2's 1
    assert abs(integrate(scheme, K, dt, 30, 0.0)) > 1e3
    assert abs(integrate(scheme, K, dt, 30, 2.0 * K)) < 1e-2


@pytest.mark.parametrize("scheme,order", [("sbdf1", 1), ("sbdf2", 2)])
def test_stabilised_scheme_keeps_its_order_and_fixed_point(scheme, order):
    K, S, T = 1.0, 2.0, 2.0
    exact = np.exp(-K * T)
    errs = [abs(integrate(scheme, K, T / n, n, S) - exact) for n in (40, 80, 160)]
    observed = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(observed - order) < 0.15), observed
    # the stabiliser is zero at a steady state: u = c stays c to round-off
    assert integrate(scheme, K, 0.7, 50, S, u0=0.3, c=0.3) == pytest.approx(0.3, abs=1e-14)


@pytest.mark.parametrize("velocity,window", [("local", 0.0), ("local", 16.0),
                                             ("cell", 0.0), ("cell", 16.0)])
def test_stabiliser_same_on_fused_and_numpy_paths(velocity, window, monkeypatch):
    """A seeded run with the stabiliser gives the same fields on the fused kernels and
    on the NumPy reference, box and windows, SBDF2 (extrapolated stabiliser)."""
    pytest.importorskip("numba")
    from spectralcells.simulation import initial_state

    over = {"domain.size": [32.0, 32.0], "cells.count": 4, "cells.radius": 4.0,
            "cells.relax": 4.0, "time.dt": 0.5, "time.scheme": "sbdf2",
            "model.velocity": velocity, "numerics.window": window,
            "numerics.stabiliser": 0.7, "model.polarity.D_pol": 0.0}
    out = []
    for backend in ("numba", "numpy"):
        monkeypatch.setenv("SPECTRALCELLS_KERNELS", backend)
        sim, st = initial_state(make_scene("", **over))
        sim.run(st, 8)
        out.append(sim.phi_on_box(st))
    assert_close(out[0], out[1], rtol=1e-10)


def test_stabiliser_changes_a_run_only_at_its_price():
    """On a short run the stabilised SBDF2 run stays within the scheme's error of the
    plain one (it is consistent), and is not identical (it is used)."""
    from spectralcells.simulation import initial_state

    over = {"domain.size": [32.0, 32.0], "cells.count": 4, "cells.radius": 4.0,
            "cells.relax": 4.0, "time.dt": 0.25, "time.scheme": "sbdf2",
            "model.velocity": "local", "model.polarity.D_pol": 0.0}
    phis = []
    for S in (0.0, 1.0):
        sim, st = initial_state(make_scene("", **{**over, "numerics.stabiliser": S}))
        sim.run(st, 16)
        phis.append(sim.grid.irfft2(st.phih))
    d = np.linalg.norm(phis[0] - phis[1]) / np.linalg.norm(phis[0])
    assert 0.0 < d < 1e-2


def test_negative_stabiliser_is_refused():
    with pytest.raises(SceneError, match="numerics.stabiliser"):
        make_scene("", **{"numerics.stabiliser": -1.0})


def test_accurate_dt_follows_the_stabiliser():
    """The accuracy guard's start-of-run warning uses the measured limit of the
    stabilised scheme, not the plain one's."""
    from spectralcells.accuracy import accurate_dt

    def lim(**over):
        return accurate_dt(make_scene("", **over))

    assert lim(**{"time.scheme": "sbdf2"}) == 1.0
    local = {"time.scheme": "sbdf2", "model.velocity": "local"}
    assert lim(**local, **{"numerics.stabiliser": 0.5}) == 2.5
    # between two measured stabilisers, the larger one's (smaller) step
    assert lim(**local, **{"numerics.stabiliser": 0.7}) == 2.0
    assert lim(**local, **{"numerics.stabiliser": 2.0}) == 1.5
    # beyond the last measured one, the plain scheme's
    assert lim(**local, **{"numerics.stabiliser": 3.0}) == 1.0
    assert lim(**{"time.scheme": "sbdf2", "numerics.stabiliser": 0.5}) == 3.0
    assert lim(**{"time.scheme": "sbdf1", "numerics.stabiliser": 0.5}) == 1.0
    assert lim(**{"time.scheme": "sbdf2", "numerics.stabiliser": 0.25}) == 1.0


def test_accurate_dt_table_is_the_measured_one():
    """The accuracy guard's limits are the committed measurement's: for each
    formulation and stabiliser, the largest held rung of validation/stabiliser.py whose
    error is below the FD reference's (docs/numerics.md's table)."""
    import csv

    from spectralcells.accuracy import ACCURATE_DT_STABILISED
    from spectralcells.bench import stabiliser_rows

    res = ROOT / "validation" / "results"

    def rows(name):
        with open(res / name, newline="") as fh:
            return list(csv.DictReader(fh))

    fd = {"local": float(next(r for r in rows("local_dt.csv") if r["window"] == "fd")["error"]),
          "cell": float(next(r for r in rows("throughput.csv") if r["method"] == "fd"
                             and r["dtype"] == "float64" and r["coupling"] == "implicit")["error"])}
    best = {}
    for r in stabiliser_rows(res):
        S = float(r["stabiliser"])
        if r["scheme"] != "sbdf2" or S < 0.5 or r["held"] != "True" \
                or r.get("dtype", "float64") != "float64":
            continue
        if float(r["error"]) < fd[r["velocity"]]:
            key = (r["scheme"], r["velocity"])
            best.setdefault(key, {})
            best[key][S] = max(best[key].get(S, 0.0), float(r["dt"]))
    assert best == ACCURATE_DT_STABILISED
