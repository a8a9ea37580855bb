"""The three polarity rules (paper eqs. 11-13)."""
import numpy as np
import pytest

from spectralcells import polarity


def _integrate(theta, mode, steps, dt=0.1, **kw):
    rng = np.random.default_rng(0)
    for _ in range(steps):
        theta = polarity.step(theta, dt, mode, kw.get("J", 0.5), kw.get("D", 0.0), rng,
                              kw.get("vx", 0.0), kw.get("vy", 0.0), kw.get("Dxx", 0.0),
                              kw.get("Dxy", 0.0))
    return theta


def test_wrap_is_half_open_interval():
    t = polarity.wrap(np.array([np.pi, -np.pi, 3 * np.pi, 0.5 - 4 * np.pi]))
    assert np.allclose(t, [np.pi, np.pi, np.pi, 0.5])


def test_signed_angle_from_b_to_a():
    assert polarity.signed_angle(0.0, 1.0, 1.0, 0.0) == pytest.approx(np.pi / 2)
    assert polarity.signed_angle(1.0, 0.0, 0.0, 1.0) == pytest.approx(-np.pi / 2)


def test_velocity_rule_relaxes_to_velocity_at_rate_J_speed():
    speed, J, dt, steps = 2.0, 0.5, 0.01, 200
    theta0 = np.array([0.3, -2.0, 3.0])
    vx, vy = speed * np.cos(1.0), speed * np.sin(1.0)
    theta = _integrate(theta0, "velocity", steps, dt=dt, J=J, vx=vx, vy=vy)
    # small angles: exponential relaxation towards the velocity direction at J |v|
    small = _integrate(np.array([1.05]), "velocity", steps, dt=dt, J=J, vx=vx, vy=vy)
    assert small[0] - 1.0 == pytest.approx(0.05 * np.exp(-J * speed * dt * steps), rel=0.02)
    assert np.all(np.abs(polarity.wrap(theta - 1.0)) < np.abs(polarity.wrap(theta0 - 1.0)))


def test_shape_rule_aligns_with_the_nearer_end_of_the_long_axis():
    # long axis along x (D_xx > 0): a polarity pointing left goes to pi, right to 0
    theta = _integrate(np.array([2.8, -0.4, 1.2]), "shape", 400, J=1.0, Dxx=1.0, Dxy=0.0)
    assert np.allclose(np.abs(polarity.wrap(theta - np.array([np.pi, 0.0, 0.0]))), 0, atol=1e-3)
    # long axis at 60 degrees
    a = np.pi / 3
    theta = _integrate(np.array([0.0]), "shape", 400, J=1.0, Dxx=np.cos(2 * a),
                       Dxy=np.sin(2 * a))
    assert theta[0] == pytest.approx(a, abs=1e-3)


def test_brownian_rule_diffuses_with_variance_D_squared_t():
    n, D, dt, steps = 20000, 0.3, 0.05, 40
    theta = _integrate(np.zeros(n), "brownian", steps, dt=dt, D=D)
    assert np.var(theta) == pytest.approx(D * D * dt * steps, rel=0.05)
    assert abs(np.mean(theta)) < 4 * D * np.sqrt(dt * steps / n)


def test_noise_free_step_leaves_generator_untouched():
    rng = np.random.default_rng(5)
    state = rng.bit_generator.state
    polarity.step(np.zeros(3), 0.1, "velocity", 0.1, 0.0, rng, 1.0, 0.0, 0.0, 0.0)
    assert rng.bit_generator.state == state
