"""Dynamics: relaxation to the tanh interface, monotone passive energy, polar
translation, symmetries, reproducibility and the implicit adhesion's stability."""
import copy

import numpy as np
import pytest
from scipy.optimize import curve_fit

from conftest import assert_close, local_cells_scene, make_scene, run_from
from spectralcells import physics, polarity
from spectralcells.observers import DivergenceGuard, SimulationDiverged
from spectralcells.simulation import Observer, Simulation, initial_state

SMALL = """
seed = 7
[domain]
size = [32, 32]
[time]
dt = 0.25
duration = 10
output_interval = 1
[cells]
count = 6
relax = 0
[model]
alpha = 0.05
zeta = 0.03
[model.polarity]
mode = "velocity"
D_pol = 0.05
"""


class Record(Observer):
    def __init__(self, every=1):
        self.every = every
        self.F, self.com = [], []

    def __call__(self, frame):
        self.F.append(frame.free_energy())
        self.com.append(physics.centre_of_mass(frame.state.phih, frame.sim.grid))


def test_isolated_cell_relaxes_to_tanh_profile():
    s = make_scene("""
[domain]
size = [24, 24]
spacing = 0.5
[time]
dt = 0.5
duration = 300
[cells]
count = 1
init = "positions"
positions = [[12.0, 12.0]]
radii = [3.0]
profile = "sharp"
relax = 0
[model]
alpha = 0.0
zeta = 0.0
""")
    sim, st = initial_state(s)
    st = sim.run(st, s.steps)
    phi = sim.grid.irfft2(st.phih)[0]
    X, Y = sim.grid.meshgrid()
    r = np.hypot(X - 12.0, Y - 12.0).ravel()
    m = s.model

    def profile(r, R_eff, a, w):
        return a * 0.5 * (1 - np.tanh((r - R_eff) / w))

    (R_eff, a, w), _ = curve_fit(profile, r, phi.ravel(), p0=(4.0, 1.0, 1.0))
    assert w == pytest.approx(m.lam, rel=0.05)          # the interface width is lam
    assert np.max(np.abs(profile(r, R_eff, a, m.lam) - phi.ravel())) < 0.02
    # The bulk sits slightly above 1, where the double well balances the area
    # pressure: 8 gamma/lam (a - 1) = 4 mu/(pi R^2) (1 - A/(pi R^2)).
    a0 = np.pi * s.cells.radius ** 2
    A = np.sum(phi ** 2) * sim.grid.dA
    predicted = (4 * m.mu / a0) * (1 - A / a0) / (8 * m.gamma / m.lam)
    assert a - 1 == pytest.approx(predicted, rel=0.2)
    assert R_eff == pytest.approx(s.cells.radius, abs=0.5)


@pytest.mark.parametrize("velocity", ["cell", "local"])
def test_passive_relaxation_decreases_free_energy_monotonically(velocity):
    s = make_scene(SMALL, **{"cells.count": 10, "model.velocity": velocity,
                             "time.duration": 30, "time.dt": 0.5})
    sim = Simulation(s, passive=True)
    _, st = initial_state(s, sim)
    rec = Record()
    sim.run(st, s.steps, [rec])
    dF = np.diff(rec.F)
    assert rec.F[-1] < 0.5 * rec.F[0]
    assert np.all(dF < 0), f"free energy rose at steps {np.nonzero(dF >= 0)[0]}"


def _polar_cell_speed(advection, dt, alpha=0.05, xi=2.0, duration=100):
    s = make_scene(f"""
[domain]
size = [32, 32]
[time]
dt = {dt}
duration = {duration}
[cells]
count = 1
init = "positions"
positions = [[16.0, 16.0]]
radii = [4.0]
relax = 0
[model]
alpha = {alpha}
xi = {xi}
zeta = 0.01
[model.polarity]
mode = "brownian"
D_pol = 0.0
[numerics]
advection = "{advection}"
""")
    sim, st = initial_state(s)
    theta = st.theta[0]
    rec = Record(every=s.steps)
    st = sim.run(st, s.steps, [rec])
    (x0, y0), (x1, y1) = [(c[0][0], c[1][0]) for c in rec.com]
    dx = physics.minimum_image(x1 - x0, 32.0)
    dy = physics.minimum_image(y1 - y0, 32.0)
    rates = sim.evaluate(st)
    return np.hypot(dx, dy) / duration, np.arctan2(dy, dx) - theta, rates


def test_single_cell_with_polar_force_moves_at_alpha_over_xi():
    """Cell formulation, exact translation: the cell velocity is alpha p / xi to
    round-off, and the centre of mass follows it up to the aliasing of the nonlinear
    terms on a grid that the moving cell samples at ever different sub-grid offsets."""
    speed, angle, rates = _polar_cell_speed("translate", 0.5)
    assert speed == pytest.approx(0.05 / 2.0, rel=1e-3)
    assert angle == pytest.approx(0.0, abs=1e-3)
    assert np.hypot(rates.vcx[0], rates.vcy[0]) == pytest.approx(0.05 / 2.0, rel=1e-12)


def test_explicit_advection_speed_converges_at_first_order():
    """Explicit advection lags (the implicit step damps the advected increment): the
    speed error is O(dt) and halves with dt."""
    errs = [abs(_polar_cell_speed("explicit", dt, duration=50)[0] - 0.025) for dt in (0.5, 0.25)]
    assert errs[0] < 0.05 * 0.025
    assert errs[0] / errs[1] == pytest.approx(2.0, abs=0.3)


def _run_from(s, phi, theta, steps):
    """Final fields and angles of ``steps`` steps from ``phi``, ``theta``."""
    sim, st = run_from(s, phi, theta, steps, seed=99)
    return sim.grid.irfft2(st.phih), st.theta


@pytest.mark.parametrize("velocity", ["cell", "local"])
def test_translation_and_rotation_commute_with_dynamics(velocity):
    s = make_scene(SMALL, **{"model.velocity": velocity, "model.polarity.mode": "shape"})
    sim, st = initial_state(s)
    phi0 = sim.grid.irfft2(st.phih)
    theta0 = st.theta
    steps = 20
    ref_phi, ref_theta = _run_from(s, phi0, theta0, steps)

    shifted_phi, shifted_theta = _run_from(s, np.roll(phi0, (5, -3), axis=(1, 2)), theta0, steps)
    assert np.allclose(shifted_phi, np.roll(ref_phi, (5, -3), axis=(1, 2)), atol=1e-9)
    assert np.allclose(shifted_theta, ref_theta, atol=1e-9)

    n = phi0.shape[-1]
    idx = (-np.arange(n)) % n

    def rot(f):  # (x, y) -> (-y, x) about the origin of the periodic grid
        return np.swapaxes(f[:, idx, :], 1, 2)

    rot_phi, rot_theta = _run_from(s, rot(phi0), polarity.wrap(theta0 + np.pi / 2), steps)
    assert np.allclose(rot_phi, rot(ref_phi), atol=1e-9)
    assert np.allclose(polarity.wrap(rot_theta - ref_theta - np.pi / 2), 0, atol=1e-9)


def test_seeded_runs_are_bit_identical():
    s = make_scene(SMALL, **{"time.scheme": "sbdf2"})
    results = []
    for seed in (7, 7, 8):
        s2 = s.with_overrides({"seed": seed})
        sim, st = initial_state(s2)
        st = sim.run(st, 30)
        results.append((st.phih.copy(), st.theta.copy()))
    assert np.array_equal(results[0][0], results[1][0])
    assert np.array_equal(results[0][1], results[1][1])
    assert not np.array_equal(results[0][1], results[2][1])


def test_implicit_adhesion_is_stable_where_explicit_diverges():
    """58 cells, paper parameters, from the paper's R/2 discs at dt = 0.5. Explicit
    adhesion acts as a diffusion of sum_j phi_j with coefficient 2 omega lam (N-1)
    whose grid-scale modes grow every step (next test) until the double well saturates
    them: the run departs from the converged solution by O(1). The implicit rank-one
    solve stays within its time-discretisation error."""
    base = make_scene("""
seed = 2
[domain]
size = [54, 54]
[time]
dt = 0.5
duration = 20
[cells]
count = 58
relax = 0
[model]
alpha = 0.0
zeta = 0.0
""")
    sim, st = initial_state(base)
    phi0, theta0 = sim.grid.irfft2(st.phih), st.theta
    ref, _ = _run_from(base.with_overrides({"time.dt": 0.1, "time.scheme": "sbdf2"}),
                       phi0, theta0, 200)
    implicit, _ = _run_from(base, phi0, theta0, base.steps)
    explicit, _ = _run_from(base.with_overrides({"numerics.adhesion": "explicit"}),
                            phi0, theta0, base.steps)
    assert np.abs(implicit - ref).max() < 0.1
    err_explicit = np.abs(explicit - ref).max()
    assert not np.isfinite(err_explicit) or err_explicit > 0.5
    area = physics.areas(implicit, sim.grid.dA)
    assert np.all(np.abs(area / (np.pi * 16) - 1) < 0.3)


def test_explicit_adhesion_grid_mode_grows_by_linear_theory():
    s = make_scene("""
seed = 2
[domain]
size = [54, 54]
[time]
dt = 0.5
[cells]
count = 58
relax = 0
[model]
alpha = 0.0
zeta = 0.0
[numerics]
adhesion = "explicit"
""")
    sim, st = initial_state(s)
    phi = sim.grid.irfft2(st.phih)
    X, Y = sim.grid.meshgrid()
    kmax = 2 * np.pi * (27 - 1) / 54   # the largest wavenumber below Nyquist
    checker = np.cos(kmax * X) * np.cos(kmax * Y)

    def one_step(f):
        return _run_from(s, f, st.theta, 1)[0].sum(axis=0)

    eps = 1e-6
    growth = np.sum((one_step(phi + eps * checker) - one_step(phi)) * checker) / (
        np.sum(checker * checker) * eps * s.cells.count)
    m, k2, dt, n = s.model, 2 * kmax ** 2, s.time.dt, s.cells.count
    predicted = (1 - dt * 2 * m.omega * m.lam * (n - 1) * k2) / (1 + dt * 2 * m.gamma * m.lam * k2)
    assert growth == pytest.approx(predicted, rel=0.05)
    assert growth < -2.5


def _observed_order(scheme, duration, dts=(0.1, 0.05), dt_ref=0.005, **overrides):
    """log2 of the error ratio of ``scheme`` at ``dts`` against an SBDF2 run at
    ``dt_ref`` from the same state (noise off), and the errors."""
    s = make_scene(SMALL, **{"model.polarity.D_pol": 0.0, "time.duration": duration,
                             **overrides})
    sim, st = initial_state(s)
    phi0, th0 = sim.grid.irfft2(st.phih), st.theta
    ref, _ = _run_from(s.with_overrides({"time.dt": dt_ref, "time.scheme": "sbdf2"}),
                       phi0, th0, round(duration / dt_ref))
    errs = []
    for dt in dts:
        got, _ = _run_from(s.with_overrides({"time.scheme": scheme, "time.dt": dt}),
                           phi0, th0, round(duration / dt))
        errs.append(np.abs(got - ref).max())
    return np.log2(errs[0] / errs[1]), errs


@pytest.mark.parametrize("scheme,order", [("sbdf1", 1), ("sbdf2", 2), ("cnab2", 2)])
def test_schemes_converge_at_their_order(scheme, order):
    observed, errs = _observed_order(scheme, 4.0)
    assert observed == pytest.approx(order, abs=0.3), errs


@pytest.mark.parametrize("scheme", ["sbdf2", "cnab2"])
def test_second_order_survives_polarity_feedback(scheme):
    """Strong velocity alignment (J_pol = 2) couples theta back into the motion; the
    polarity drift is advanced by Adams-Bashforth at the scheme's order, so the scheme
    stays second order."""
    observed, errs = _observed_order(scheme, 8.0, **{"model.polarity.J_pol": 2.0})
    # forward Euler on theta gives 1.72 (sbdf2) and 1.64 (cnab2) here
    assert observed == pytest.approx(2.0, abs=0.15), errs


# ---------------------------------------------------------------------------------------
# eq. 2's pointwise velocity (model.velocity = "local")

@pytest.mark.parametrize("window", [0.0, 24.0])
def test_pointwise_velocity_is_what_the_step_advects_with(window):
    """``v_i . grad phi_i`` of :meth:`CellLayer.pointwise_velocity` is the advective
    part of the local formulation's explicit rate, to round-off: the rate with the
    advection switched off differs by exactly that."""
    s = local_cells_scene(3, **{"numerics.window": window})
    sim, st = initial_state(s)
    layer, g = sim.layer, sim.cell_grid
    ux, uy = layer.pointwise_velocity(st.phih, st.theta, st.origin)
    full = layer._explicit_numpy(st.phih, st.theta, None, st.origin)
    layer.advect = "none"
    bare = layer._explicit_numpy(st.phih, st.theta, None, st.origin)
    gx, gy = g.irfft2(g.ikx * st.phih), g.irfft2(g.iky * st.phih)
    assert np.abs(ux).max() > 1e-3          # the terms are there
    assert_close(g.irfft2(full.Nh - bare.Nh), -(ux * gx + uy * gy), rtol=1e-10)


def test_pointwise_velocity_at_a_lone_cells_centre_is_its_polar_drive():
    """One disc centred on a grid point, no other cell: there grad phi = 0 by symmetry,
    so eq. 2 leaves ``v = alpha phi p / xi`` (the active stress of a disc is uniform in
    its bulk)."""
    s = local_cells_scene(1, **{"model.zeta": 0.0})
    sim, st = initial_state(s)
    ux, uy = sim.layer.pointwise_velocity(st.phih, st.theta, st.origin)
    phi = sim.cell_grid.irfft2(st.phih)[0]
    c = phi.shape[0] // 2, phi.shape[1] // 2
    expect = 0.05 * phi[c] / 2.0 * np.array([np.cos(st.theta[0]), np.sin(st.theta[0])])
    assert np.array([ux[0][c], uy[0][c]]) == pytest.approx(expect, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("window", [0.0, 24.0])
def test_the_support_speed_is_the_largest_pointwise_speed_on_the_cells_supports(window):
    """``Rates.speed`` of the fused pass and of the NumPy reference is the largest
    ``|v_i|`` of :meth:`CellLayer.pointwise_velocity` where ``phi_i > SUPPORT``."""
    from spectralcells.kernels import SUPPORT

    s = local_cells_scene(3, **{"numerics.window": window})
    sim, st = initial_state(s)
    layer = sim.layer
    ux, uy = layer.pointwise_velocity(st.phih, st.theta, st.origin)
    phi = sim.cell_grid.irfft2(st.phih)
    expect = np.sqrt(np.where(phi > SUPPORT, ux * ux + uy * uy, 0.0).max())
    assert expect > 1e-3
    assert sim.evaluate(st).speed == pytest.approx(expect, rel=1e-10)
    ref = layer._explicit_numpy(st.phih, st.theta, None, st.origin)
    assert ref.speed == pytest.approx(expect, rel=1e-10)


def test_a_step_past_the_displacement_limit_is_m_steps_of_a_fraction_of_it():
    """With ``time.max_displacement = d`` below the step's largest displacement ``dt
    speed``, one step of ``dt`` is, bit for bit, ``m = ceil(dt speed / d)`` steps of
    ``dt / m`` from a
    restarted history (noise included), and the run's step count and time are those
    of the whole steps."""
    over = {"model.polarity.D_pol": 0.05, "time.scheme": "sbdf2"}
    s = local_cells_scene(3, **over)
    sim, st = initial_state(s)
    st = sim.advance(st, sim.evaluate(st))          # a history level to restart
    speed = sim.evaluate(st).speed
    d = 0.3 * s.time.dt * speed                     # m = ceil(1 / 0.3) = 4
    sub = Simulation(local_cells_scene(3, **over, **{"time.max_displacement": d}))
    a = copy.deepcopy(st)
    a = sub.advance(a, sub.evaluate(a))
    assert (a.step, a.time) == (st.step + 1, st.time + s.time.dt)
    assert sub.substeps == {"steps": 1, "extra": 3, "largest": 4}
    assert a.history.levels == []                   # the next whole step restarts
    fine = Simulation(local_cells_scene(3, **over, **{"time.dt": s.time.dt / 4}))
    b = copy.deepcopy(st)
    b.history.levels, b.theta_drift, b.step = [], None, 4 * st.step
    b = fine.run(b, 4)
    np.testing.assert_array_equal(a.phih, b.phih)
    np.testing.assert_array_equal(a.theta, b.theta)
    # below the limit nothing changes
    calm = Simulation(local_cells_scene(3, **over, **{"time.max_displacement": 2 * s.time.dt * speed}))
    c, d = copy.deepcopy(st), copy.deepcopy(st)
    c = calm.advance(c, calm.evaluate(c))
    d = sim.advance(d, sim.evaluate(d))
    np.testing.assert_array_equal(c.phih, d.phih)
    assert calm.substeps["steps"] == 0


def _fast_lone_cell(dt, max_displacement, duration=40.0):
    """``(largest phi, centre-of-mass speed at the end, sub-step tally)`` of one cell
    of the local formulation driven at ``alpha = 2`` (pointwise speeds near 2)."""
    s = local_cells_scene(1, **{"model.zeta": 0.0, "model.alpha": 2.0, "model.xi": 1.0,
                                "model.polarity.D_pol": 0.0, "time.dt": dt,
                                "time.max_displacement": max_displacement,
                                "time.duration": duration})
    sim, st = initial_state(s)
    top = 0.0
    for _ in range(s.steps):
        rates = sim.evaluate(st)
        top = max(top, float(np.abs(rates.phi).max()))
        if not top < 10:
            break
        st = sim.advance(st, rates)
    r = sim.evaluate(st)
    return top, float(np.hypot(r.vcx, r.vcy)[0]), sim.substeps


def test_substeps_hold_a_fast_cell_that_the_explicit_advection_loses():
    """At ``dt = 0.5`` a cell whose pointwise speed is about 2 (a step's displacement 1) blows
    up within a few time units; with ``time.max_displacement = 0.4`` the same step runs, and
    the cell moves at the speed of a run at a tenth of the step within 20 %."""
    top, _, _ = _fast_lone_cell(0.5, 0.0)
    assert top > 10
    top, speed, tally = _fast_lone_cell(0.5, 0.4)
    _, speed_ref, _ = _fast_lone_cell(0.05, 0.0)
    assert top < 1.3
    assert tally["largest"] >= 3
    assert speed == pytest.approx(speed_ref, rel=0.2)


def test_pointwise_velocity_is_refused_for_rigid_cells():
    s = local_cells_scene(1, **{"model.velocity": "cell"})
    sim, st = initial_state(s)
    with pytest.raises(ValueError, match="local formulation"):
        sim.layer.pointwise_velocity(st.phih, st.theta, st.origin)


@pytest.mark.parametrize("velocity", ["cell", "local"])
def test_without_a_polar_force_the_polarity_rule_does_not_enter_the_fields(velocity):
    """At ``alpha = 0`` the polarity moves nothing, so the three rules give the same
    fields bit for bit, noise and all (the stability diagrams' ``alpha = 0`` column is
    one set of runs for the shape, velocity and Brownian diagrams); at ``alpha > 0``
    they differ (the control)."""
    fields = {}
    for alpha in (0.0, 0.05):
        for mode in ("shape", "velocity", "brownian"):
            s = make_scene(SMALL, **{"model.velocity": velocity, "model.alpha": alpha,
                                     "model.zeta": 0.02, "model.polarity.mode": mode,
                                     "model.polarity.D_pol": 0.1})
            sim, st = initial_state(s)
            fields[alpha, mode] = _run_from(s, sim.grid.irfft2(st.phih), st.theta, 20)[0]
    for mode in ("velocity", "brownian"):
        assert np.array_equal(fields[0.0, mode], fields[0.0, "shape"])
        assert np.abs(fields[0.05, mode] - fields[0.05, "shape"]).max() > 1e-6
