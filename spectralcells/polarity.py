"""The three polarity rules of Zhang et al. (2020), section 2.3, eqs. 11-13.

``theta`` is ``(cell,)`` in ``(-pi, pi]``; updates are Euler-Maruyama with
``dW ~ N(0, dt)``. ``angle(a, b)`` is the signed angle from ``b`` to ``a``.

The paper writes the velocity rule with the prefactor ``|A_i v_i|``; with its stated
alignment time (one cell diameter of travel) the prefactor must be the speed
``|v_i|``, which is what is used here.
"""
from __future__ import annotations

import numpy as np

MODES = ("velocity", "shape", "brownian")


def wrap(theta):
    """Fold angles into ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - theta, 2.0 * np.pi)


def signed_angle(ax, ay, bx, by):
    """Signed angle from vector ``b`` to vector ``a``, in ``(-pi, pi]``."""
    return np.arctan2(bx * ay - by * ax, bx * ax + by * ay)


def long_axis(Dxx, Dxy):
    """Unit long axis ``n`` of ``D = S (n n^T - I/2)``: its angle is ``atan2(D_xy, D_xx)/2``."""
    a = 0.5 * np.arctan2(Dxy, Dxx)
    return np.cos(a), np.sin(a)


def drift(mode, theta, J_pol, vx, vy, Dxx, Dxy):
    """Deterministic part ``d theta/dt`` of the rule ``mode``."""
    if mode == "brownian" or J_pol == 0.0:
        return np.zeros_like(theta)
    px, py = np.cos(theta), np.sin(theta)
    if mode == "velocity":
        speed = np.hypot(vx, vy)
        return -J_pol * speed * signed_angle(px, py, vx, vy)
    if mode == "shape":
        nx, ny = long_axis(Dxx, Dxy)
        flip = np.where(nx * px + ny * py < 0.0, -1.0, 1.0)   # n_i . p_i >= 0
        D = np.hypot(Dxx, Dxy)
        return -J_pol * D * signed_angle(px, py, flip * nx, flip * ny)
    raise ValueError(f"unknown polarity mode {mode!r}")


# Adams-Bashforth weights of the drift at levels n, n-1, ...: the polarity is advanced
# at the order of the IMEX scheme's explicit part, so that a second-order scheme stays
# second order when the polarity feeds back on the motion.
AB_WEIGHTS = {1: (1.0,), 2: (1.5, -0.5)}


def advance(theta, dt, drifts, D_pol, rng):
    """``theta + dt sum_j w_j drifts[j] + D_pol dW``: Adams-Bashforth for the drift
    (``drifts`` newest first; its length sets the order), Euler-Maruyama for the
    additive noise. Draws ``len(theta)`` normals from ``rng`` only when ``D_pol > 0``,
    so noise-free runs leave the generator untouched."""
    weights = AB_WEIGHTS[len(drifts)]
    new = theta + dt * sum(w * f for w, f in zip(weights, drifts))
    if D_pol > 0.0:
        new = new + D_pol * np.sqrt(dt) * rng.standard_normal(theta.shape[0])
    return wrap(new)


def step(theta, dt, mode, J_pol, D_pol, rng, vx, vy, Dxx, Dxy):
    """One Euler-Maruyama step of the rule ``mode``."""
    return advance(theta, dt, (drift(mode, theta, J_pol, vx, vy, Dxx, Dxy),), D_pol, rng)
