"""The implicit rigid-body velocity coupling (spectralcells.coupling)."""
import numpy as np
import pytest

from conftest import make_scene
from spectralcells import checkpoint as ck, coupling as cp, kernels
from spectralcells.guards import DivergenceGuard, SimulationDiverged
from spectralcells.simulation import Simulation, initial_state

needs_numba = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba not installed")

TWO = """
[domain]
size = [32, 24]
spacing = {h}
[time]
dt = 1.0
duration = 1
[cells]
count = 2
relax = 0
[model]
alpha = 0.0
zeta = 0.0
omega = 0.0
[numerics]
coupling = "implicit"
"""


def _two_cells(h, gap=7.0):
    """Two tanh discs of radius R whose centres are ``gap < 2R`` apart along x."""
    sim = Simulation(make_scene(TWO.format(h=h)))
    g, s = sim.grid, sim.scene
    X, Y = np.meshgrid(g.x, g.y)
    phi = np.stack([0.5 * (1 - np.tanh((np.hypot(X - cx, Y - 12) - s.cells.radius)
                                       / s.model.lam)) for cx in (16 - gap / 2, 16 + gap / 2)])
    return sim, sim.state_from_fields(phi, np.zeros(2), np.random.default_rng(0))


def _forces(sim, phih):
    """The explicit total forces ``(2, cell)`` (no coupling solve)."""
    lay = sim.layer
    c, lay.coupling = lay.coupling, None
    try:
        r = lay.explicit(phih, np.zeros(sim.n))
    finally:
        lay.coupling = c
    return np.array([r.vx, r.vy]) * sim.model.xi


@pytest.mark.parametrize("h, tol", [(1.0, 0.15), (0.5, 0.05)])
def test_pair_stiffness_matches_the_force_jacobian(h, tol):
    """``K_ab`` is the Jacobian of the force on cell a with respect to a rigid
    displacement of b (numerical, by exact Fourier shifts of b), and minus the one
    with respect to a itself; along the line of centres it is within the
    central-difference gradients' error (12 % at h = 1, 3 % at h = 0.5)."""
    sim, st = _two_cells(h)
    g = sim.grid
    d = 1e-3
    J = (_forces(sim, st.phih * g.shift_factors(np.array([0.0, d]), np.zeros(2)))
         - _forces(sim, st.phih * g.shift_factors(np.array([0.0, -d]), np.zeros(2)))) / (2 * d)
    assert J[0, 0] > 0.2          # pushing b towards a pushes a away
    assert J[0, 1] == pytest.approx(-J[0, 0], rel=1e-2)   # translation invariance
    a, b, kxx, kxy, kyy = sim.layer.coupling.stiffness(g.irfft2(st.phih))
    assert (list(a), list(b)) == ([0], [1])
    assert kxx[0] == pytest.approx(J[0, 0], rel=tol)
    assert abs(kxy[0]) < 1e-12 and 0 <= kyy[0] < 1e-3 * kxx[0]


def _layer_phi(n=7, L=32, seed=3):
    rng = np.random.default_rng(seed)
    x = np.arange(L, dtype=float)
    X, Y = np.meshgrid(x, x)
    centres = rng.uniform(0, L, (n, 2))
    phi = []
    for cx, cy in centres:
        dx = (X - cx + L / 2) % L - L / 2
        dy = (Y - cy + L / 2) % L - L / 2
        phi.append(0.5 * (1 - np.tanh((np.hypot(dx, dy) - 6.0) / 1.5)))
    return np.array(phi)


@needs_numba
def test_stiffness_kernels_match_numpy_reference():
    phi = _layer_phi()
    c = cp.RigidCoupling(len(phi), 0.4, 1.5, 1.0, 1.0, (1.0, 1.0), 1.0, shape=phi.shape[1:])
    a, b, kxx, kxy, kyy = c.stiffness(phi)
    T = cp.pair_stiffness_reference(phi, c.c, 1.0, 1.0)
    ra, rb = np.nonzero(np.any(T != 0, axis=2))
    order = np.lexsort((b, a))
    assert np.array_equal(a[order], ra) and np.array_equal(b[order], rb)
    ref = cp.psd_part(*(-T[ra, rb].T))
    for got, want in zip((kxx, kxy, kyy), ref):
        np.testing.assert_allclose(got[order], want, rtol=1e-12, atol=1e-15)
    # the cover filled in the fused local-rate pass is the standalone one
    cnt, occ = c.cnt.copy(), c.occ.copy()
    n, ny, nx = phi.shape
    rate, fx, fy = np.empty_like(phi), np.zeros(n), np.zeros(n)
    zeros = np.zeros((ny, nx))
    z = np.zeros(n, np.int64)
    kernels.local_rate(phi, phi, z, z, np.arange(n), np.zeros((n, 4)), 0.0, 0.0, 0.0, zeros,
                       zeros, zeros, zeros, True, 1.0, rate, fx, fy, True, cp.THRESHOLD,
                       c.cnt, c.occ)
    assert np.array_equal(cnt, c.cnt)
    for j, k in zip(*np.nonzero(cnt)):
        assert np.array_equal(occ[j, k, :cnt[j, k]], c.occ[j, k, :cnt[j, k]])


@needs_numba
def test_the_psd_kernel_is_numpys_psd_part():
    """The fused path's PSD part, pair by pair, against the NumPy expression: random
    tensors of both signs, a degenerate one (xx = yy, xy = 0) and a zero one."""
    rng = np.random.default_rng(2)
    T = rng.normal(size=(60, 3))
    T[5] = (0.3, 0.0, 0.3)
    T[6] = 0.0
    K = np.full((3, 64), 7.0)
    kernels.psd_part_pairs(T, 60, K[0], K[1], K[2])
    for got, want in zip(K, cp.psd_part(-T[:, 0], -T[:, 1], -T[:, 2])):
        np.testing.assert_allclose(got[:60], want, rtol=1e-13, atol=1e-15)
        assert (got[60:] == 7.0).all()       # only the pairs asked for


def test_psd_part_clips_negative_eigenvalues():
    rng = np.random.default_rng(0)
    xx, xy, yy = rng.normal(size=(3, 50))
    pxx, pxy, pyy = cp.psd_part(xx, xy, yy)
    for i in range(50):
        w, v = np.linalg.eigh([[xx[i], xy[i]], [xy[i], yy[i]]])
        want = (v * np.maximum(w, 0)) @ v.T
        np.testing.assert_allclose([[pxx[i], pxy[i]], [pxy[i], pyy[i]]], want, atol=1e-12)


@needs_numba
def test_cg_solve_matches_sparse_direct_solve_and_conserves_total_force():
    """``(xi + dt L)`` annihilates nothing but adds nothing to a common translation:
    the velocities sum to the total force over xi, with and without the increment."""
    from scipy.sparse.linalg import spsolve

    phi = _layer_phi(n=9)
    c = cp.RigidCoupling(len(phi), 0.4, 1.5, 1.0, 1.0, (1.0, 1.0), 2.0, shape=phi.shape[1:])
    rhs = np.random.default_rng(1).normal(size=2 * len(phi))
    np.testing.assert_allclose(c.solve(phi, rhs), spsolve(c.matrix(phi), rhs), atol=1e-11)
    assert c.iterations > 1 and c.pairs > 3
    fx, fy = rhs[0::2], rhs[1::2]
    vprev = np.random.default_rng(2).normal(size=(2, len(phi)))
    for prev in (None, vprev):
        vx, vy = c.velocities(phi, fx, fy, prev)
        assert vx.sum() == pytest.approx(fx.sum(), abs=1e-11)
        assert vy.sum() == pytest.approx(fy.sum(), abs=1e-11)


QUARTER = {"seed": 1, "domain.size": [54.0, 54.0], "cells.count": 58, "cells.relax": 200,
           "time.dt": 1.0, "time.duration": 60.0, "time.output_interval": 1.0,
           "guards.every": 5}


def test_implicit_coupling_holds_where_explicit_rings():
    """58 cells at the paper's packing and parameters, SBDF1 at dt = 1: the explicit
    coupling's relative cell motion overshoots and a guard stops the run within 60
    time units; the implicit coupling runs through, its cells moving a tenth of an
    interface width per step."""
    s = make_scene("", **{**QUARTER, "time.dt": 0.5, "time.output_interval": 0.5,
                          "cells.relax": 100, "time.duration": 1.0})
    sim, st = initial_state(s)
    phi, theta = sim.grid.irfft2(st.phih), st.theta
    for coupling, stable in (("explicit", False), ("implicit", True)):
        run = make_scene("", **{**QUARTER, "cells.relax": 0, "numerics.coupling": coupling})
        sim = Simulation(run)
        state = sim.state_from_fields(phi, theta, np.random.default_rng(2))
        guard = DivergenceGuard.from_scene(run)
        if stable:
            state = sim.run(state, run.steps, [guard])
            v = np.hypot(*state.velocity)
            assert v.max() * run.time.dt / run.model.lam < 0.3
        else:
            with pytest.raises(SimulationDiverged):
                sim.run(state, run.steps, [guard])


def test_implicit_coupling_is_consistent():
    """As dt -> 0 the implicit coupling's trajectory converges to the explicit one's
    (the correction is a higher-order term): the centre-of-mass difference after 20
    time units falls at least 1.8x per halving of dt."""
    s = make_scene("", **{**QUARTER, "cells.count": 12, "domain.size": [24.0, 24.0],
                          "cells.relax": 40, "time.dt": 0.5, "time.duration": 20.0,
                          "time.output_interval": 0.5})
    sim, st = initial_state(s)
    phi, theta = sim.grid.irfft2(st.phih), st.theta

    def com(coupling, dt):
        run = s.with_overrides({"numerics.coupling": coupling, "time.dt": dt,
                                "time.output_interval": dt, "model.polarity.D_pol": 0.0})
        sm = Simulation(run)
        state = sm.run(sm.state_from_fields(phi, theta, np.random.default_rng(2)), run.steps)
        from spectralcells import physics
        return np.array(physics.centre_of_mass(state.phih, sm.grid))

    diffs = [np.abs(com("implicit", dt) - com("explicit", dt)).max() for dt in (0.4, 0.2, 0.1)]
    assert diffs[0] > 1e-6
    assert diffs[0] / diffs[1] > 1.8 and diffs[1] / diffs[2] > 1.8


def test_implicit_coupling_resumes_bit_for_bit(tmp_path):
    """The previous step's velocities are part of the state: a run checkpointed and
    reloaded half-way ends bit-identical to an uninterrupted one."""
    s = make_scene("", **{**QUARTER, "cells.count": 12, "domain.size": [24.0, 24.0],
                          "cells.relax": 20, "time.duration": 10.0,
                          "numerics.coupling": "implicit"})
    sim, st = initial_state(s)
    full = sim.run(st, 10)
    sim2, st2 = initial_state(s)
    half = sim2.run(st2, 5)
    assert half.velocity is not None
    path = tmp_path / "c.ckpt.npz"
    ck.save(path, s, half)
    back = ck.load(path).state
    sim3 = Simulation(s)
    end = sim3.run(back, 5)
    assert np.array_equal(end.phih, full.phih) and np.array_equal(end.theta, full.theta)
    assert np.array_equal(end.velocity, full.velocity)


def test_coupling_solver_only_where_cells_interact():
    """Implicit is the default; one cell, no repulsion, or the explicit coupling build
    no solver (a term that is not there costs nothing)."""
    four = {"cells.count": 4, "domain.size": [24.0, 24.0]}
    assert Simulation(make_scene("", **four)).layer.coupling is not None
    assert Simulation(make_scene("", **{"cells.count": 1})).layer.coupling is None
    assert Simulation(make_scene("", **four, **{"model.kappa": 0.0})).layer.coupling is None
    assert Simulation(make_scene("", **four, **{"numerics.coupling": "explicit"})
                      ).layer.coupling is None


def test_fallback_without_buffers_gives_the_same_velocities():
    """Without numba the coupling assembles the sparse matrix from the NumPy pair
    stiffnesses and solves directly; it must give the fast path's velocities."""
    phi = _layer_phi(n=8, seed=5)
    args = (len(phi), 0.4, 1.5, 1.0, 1.0, (1.0, 1.0), 1.5)
    fast = cp.RigidCoupling(*args, shape=phi.shape[1:])
    slow = cp.RigidCoupling(*args)            # no cover buffers: the reference path
    slow.cnt = None
    f = np.random.default_rng(3).normal(size=(2, len(phi)))
    prev = np.random.default_rng(4).normal(size=(2, len(phi)))
    for v_prev in (None, prev):
        got = fast.velocities(phi, *f, v_prev) if kernels.AVAILABLE else None
        want = slow.velocities(phi, *f, v_prev)
        if got is not None:
            np.testing.assert_allclose(got, want, atol=1e-11)
    assert slow.pairs > 3


@pytest.mark.parametrize("scheme,order", [("sbdf1", 1), ("sbdf2", 2), ("cnab2", 2)])
def test_schemes_keep_their_order_with_implicit_coupling(scheme, order):
    """The coupling solves for the velocity's increment, so its correction to the
    explicit velocity is O(dt^2): every scheme keeps its order (six interacting cells,
    error against SBDF2 at dt = 0.005 with the same coupling)."""
    from test_dynamics import _observed_order

    observed, errs = _observed_order(scheme, 4.0, **{"numerics.coupling": "implicit"})
    assert observed == pytest.approx(order, abs=0.3), errs


@needs_numba
def test_ill_conditioned_solve_falls_back_to_direct(monkeypatch):
    """When conjugate gradients stall (dt k/xi enormous: a diverging run at a large
    step) the solve falls back to the direct one instead of failing."""
    from scipy.sparse.linalg import spsolve

    phi = _layer_phi(n=9)
    c = cp.RigidCoupling(len(phi), 0.4, 1.5, 1.0, 1.0, (1.0, 1.0), 1e6, shape=phi.shape[1:])
    rhs = np.random.default_rng(1).normal(size=2 * len(phi))
    monkeypatch.setattr(cp, "CG_MAXIT", 1)
    x = c.solve(phi, rhs)
    assert c.iterations >= 1
    np.testing.assert_allclose(x, spsolve(c.matrix(phi), rhs), rtol=1e-9, atol=1e-12)
