"""Finite-difference reference solver: the yardstick the spectral solver is checked against.

The same equations as ``spectralcells`` (docs/model.md),
discretised the way established phase-field codes do it: second-order central
differences for first derivatives, the five-point Laplacian, explicit Heun
(predictor-corrector, second order) time stepping, on the same periodic grid.

It is deliberately independent: it imports nothing from ``spectralcells`` except the
scene (to read parameters). Physics, derivatives, centres of mass, the deformation
tensor and the polarity rules are all written again here from the equations, so a
sign error in one implementation cannot hide in both. It is slow; that is fine.

Equations (``phi`` is ``(cell, ny, nx)``, ``A_i = int phi_i^2``, ``a0 = pi R^2``)::

    d phi_i/dt = -dF/dphi_i - v_i . grad phi_i
    dF/dphi_i  = gamma (8 phi_i (1-phi_i)(1-2 phi_i)/lam - 2 lam lap phi_i)
               - (4 mu/a0)(1 - A_i/a0) phi_i
               + (2 kappa/lam) phi_i sum_{j!=i} phi_j^2 - 2 omega lam sum_{j!=i} lap phi_j
    D_i = -int (grad phi_i grad phi_i^T - tr/2),  sigma = -zeta sum_i phi_i D_i,  f = div sigma

velocity ``cell``:  ``xi V_i = int P grad phi_i + int phi_i f + alpha p_i``,
                    ``P = sum_j phi_j dF_int/dphi_j`` (repulsion + adhesion);
velocity ``local``: ``xi v_i(x) = dF/dphi_i grad phi_i + alpha phi_i p_i + f``.

Polarity (deterministic part advanced with Heun too; noise, if any, Euler-Maruyama):
velocity ``-J |v| angle(p, v)``, shape ``-J |D| angle(p, n)`` with ``n . p >= 0``,
brownian ``0``; ``v`` is the centre-of-mass velocity (``V_i`` in the cell formulation,
the rate of change of the circular-mean centre in the local one).

Usage::

    python validation/fd_reference.py validation/scenes/two_cells.toml --out out/fd.nc

runs the scene from its initial fields (``--init``: an ``.npz`` with ``phi`` and
``theta``; default: the validation scenes' initial fields) and writes the spectral
solver's netCDF format.
"""
from __future__ import annotations

import argparse
import math
import sys
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from spectralcells import scene as scene_mod


class FDDiverged(RuntimeError):
    """The explicit scheme blew up (non-finite or out-of-range ``phi``)."""


# ---------------------------------------------------------------------------------------
# stencils (periodic, last two axes are y, x)

def laplacian(f, h):
    """Five-point Laplacian."""
    return (np.roll(f, 1, -1) + np.roll(f, -1, -1) + np.roll(f, 1, -2) + np.roll(f, -1, -2)
            - 4.0 * f) / (h * h)


def gradient(f, h):
    """Second-order central differences ``(d_x f, d_y f)``."""
    return ((np.roll(f, -1, -1) - np.roll(f, 1, -1)) / (2.0 * h),
            (np.roll(f, -1, -2) - np.roll(f, 1, -2)) / (2.0 * h))


def forward_gradient(f, h):
    """One-sided differences: the gradient whose squared sum the 5-point Laplacian
    minimises (used for the discrete free energy only)."""
    return (np.roll(f, -1, -1) - f) / h, (np.roll(f, -1, -2) - f) / h


# ---------------------------------------------------------------------------------------
# geometry

def circular_mean_modes(f, L, axis_len, axis):
    """First Fourier mode ``sum f exp(-2 pi i x / L)`` along ``axis`` (-1: x, -2: y),
    summed over the other axis; shape ``(cell,)``."""
    x = np.arange(axis_len) * (L / axis_len)
    e = np.exp(-2j * np.pi * x / L)
    if axis == -1:
        return np.einsum("ijk,k->i", f, e)
    return np.einsum("ijk,j->i", f, e)


def centre_of_mass(phi, Lx, Ly):
    """Circular-mean centres ``(x, y)`` in ``[0, L)``, each ``(cell,)``."""
    ny, nx = phi.shape[-2:]
    cx = circular_mean_modes(phi, Lx, nx, -1)
    cy = circular_mean_modes(phi, Ly, ny, -2)
    return ((-np.angle(cx) / (2 * np.pi) * Lx) % Lx, (-np.angle(cy) / (2 * np.pi) * Ly) % Ly)


def centre_of_mass_rate(phi, rate, Lx, Ly):
    """``d/dt`` of :func:`centre_of_mass` given ``d phi/dt``: ``-Im(c'/c) L/(2 pi)``."""
    ny, nx = phi.shape[-2:]
    cx, rx = (circular_mean_modes(a, Lx, nx, -1) for a in (phi, rate))
    cy, ry = (circular_mean_modes(a, Ly, ny, -2) for a in (phi, rate))
    return -np.imag(rx / cx) * Lx / (2 * np.pi), -np.imag(ry / cy) * Ly / (2 * np.pi)


def signed_angle(ax, ay, bx, by):
    """Signed angle from ``b`` to ``a``."""
    return np.arctan2(bx * ay - by * ax, bx * ax + by * ay)


def wrap(theta):
    """Angles into ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - theta, 2.0 * np.pi)


# ---------------------------------------------------------------------------------------
# the right-hand side

@dataclass
class Diagnostics:
    area: np.ndarray
    Dxx: np.ndarray
    Dxy: np.ndarray
    vx: np.ndarray      # centre-of-mass velocity (polarity, output)
    vy: np.ndarray


class FDModel:
    """Right-hand side of the model for one scene on a ``(ny, nx)`` grid of spacing ``h``."""

    def __init__(self, scene):
        self.scene = scene
        self.m = scene.model
        self.h = scene.domain.spacing
        self.Lx, self.Ly = scene.domain.size
        self.R = scene.cells.radius
        self.dA = self.h * self.h

    def rates(self, phi, theta):
        """``(d phi/dt, d theta/dt, Diagnostics)`` at the state ``(phi, theta)``."""
        m, h, dA = self.m, self.h, self.dA
        n = phi.shape[0]
        a0 = math.pi * self.R ** 2
        lap = laplacian(phi, h)
        gx, gy = gradient(phi, h)
        area = np.einsum("ijk,ijk->i", phi, phi) * dA

        dF = (8.0 * m.gamma / m.lam) * phi * (1.0 - phi) * (1.0 - 2.0 * phi) \
            - 2.0 * m.gamma * m.lam * lap \
            - ((4.0 * m.mu / a0) * (1.0 - area / a0))[:, None, None] * phi
        dF_int = None
        if n > 1:
            Q = np.sum(phi * phi, axis=0)
            lap_S = np.sum(lap, axis=0)
            dF_int = (2.0 * m.kappa / m.lam) * phi * (Q - phi * phi) \
                - 2.0 * m.omega * m.lam * (lap_S - lap)
            dF = dF + dF_int

        Dxx = -0.5 * np.sum(gx * gx - gy * gy, axis=(1, 2)) * dA
        Dxy = -np.sum(gx * gy, axis=(1, 2)) * dA

        fx = fy = None
        if m.zeta != 0.0:
            sxx = -m.zeta * np.einsum("i,ijk->jk", Dxx, phi)
            sxy = -m.zeta * np.einsum("i,ijk->jk", Dxy, phi)
            sxx_x, sxx_y = gradient(sxx, h)
            sxy_x, sxy_y = gradient(sxy, h)
            fx = sxx_x + sxy_y          # sigma is symmetric and traceless: s_yy = -s_xx
            fy = sxy_x - sxx_y
        px, py = np.cos(theta), np.sin(theta)

        if m.velocity == "cell":
            Fx = m.alpha * px
            Fy = m.alpha * py
            if dF_int is not None:
                P = np.sum(phi * dF_int, axis=0)
                Fx = Fx + np.einsum("jk,ijk->i", P, gx) * dA
                Fy = Fy + np.einsum("jk,ijk->i", P, gy) * dA
            if fx is not None:
                Fx = Fx + np.einsum("ijk,jk->i", phi, fx) * dA
                Fy = Fy + np.einsum("ijk,jk->i", phi, fy) * dA
            Vx, Vy = Fx / m.xi, Fy / m.xi
            dphi = -dF - (Vx[:, None, None] * gx + Vy[:, None, None] * gy)
        else:
            vx = dF * gx + m.alpha * px[:, None, None] * phi
            vy = dF * gy + m.alpha * py[:, None, None] * phi
            if fx is not None:
                vx = vx + fx
                vy = vy + fy
            dphi = -dF - (vx * gx + vy * gy) / m.xi
            Vx, Vy = centre_of_mass_rate(phi, dphi, self.Lx, self.Ly)

        dtheta = self.polarity_drift(theta, px, py, Vx, Vy, Dxx, Dxy)
        return dphi, dtheta, Diagnostics(area, Dxx, Dxy, Vx, Vy)

    def polarity_drift(self, theta, px, py, vx, vy, Dxx, Dxy):
        p = self.m.polarity
        if p.mode == "brownian" or p.J_pol == 0.0 or self.m.alpha == 0.0:
            return np.zeros_like(theta)
        if p.mode == "velocity":
            return -p.J_pol * np.hypot(vx, vy) * signed_angle(px, py, vx, vy)
        a = 0.5 * np.arctan2(Dxy, Dxx)            # long axis of D = S (n n^T - I/2)
        nx, ny = np.cos(a), np.sin(a)
        s = np.where(nx * px + ny * py < 0.0, -1.0, 1.0)
        return -p.J_pol * np.hypot(Dxx, Dxy) * signed_angle(px, py, s * nx, s * ny)

    def free_energy(self, phi):
        """Discrete free energy (forward-difference gradients)."""
        m, dA = self.m, self.dA
        gx, gy = forward_gradient(phi, self.h)
        g2 = np.sum(gx * gx + gy * gy, axis=(1, 2)) * dA
        well = 4.0 * np.sum((phi * (1.0 - phi)) ** 2, axis=(1, 2)) * dA
        F = np.sum(m.gamma / m.lam * (well + m.lam ** 2 * g2))
        area = np.einsum("ijk,ijk->i", phi, phi) * dA
        F += np.sum(m.mu * (1.0 - area / (math.pi * self.R ** 2)) ** 2)
        if phi.shape[0] > 1:
            Q = np.sum(phi * phi, axis=0)
            F += m.kappa / m.lam * 0.5 * np.sum(Q * Q - np.sum(phi ** 4, axis=0)) * dA
            Sx, Sy = forward_gradient(phi.sum(axis=0), self.h)
            gS = np.sum(Sx * Sx + Sy * Sy) * dA
            F += 2.0 * m.omega * m.lam * 0.5 * (gS - np.sum(g2))
        return float(F)


# ---------------------------------------------------------------------------------------
# time stepping

@dataclass
class FDResult:
    """Frames of an FD run: ``phi`` ``(frame, cell, ny, nx)``; series ``(frame, cell)``."""

    time: list = field(default_factory=list)
    phi: list = field(default_factory=list)
    theta: list = field(default_factory=list)
    com_x: list = field(default_factory=list)
    com_y: list = field(default_factory=list)
    vel_x: list = field(default_factory=list)
    vel_y: list = field(default_factory=list)
    area: list = field(default_factory=list)
    D_xx: list = field(default_factory=list)
    D_xy: list = field(default_factory=list)
    free_energy: list = field(default_factory=list)
    wall: float = 0.0
    steps: int = 0


def run(scene, phi0, theta0, every: int | None = None, rng=None, energy: bool = False,
        check_every: int = 10) -> FDResult:
    """Integrate ``scene.steps`` Heun steps of ``scene.time.dt`` from ``(phi0, theta0)``.

    Frames are recorded at step 0 and every ``every`` steps (default: the scene's
    output interval). Raises :class:`FDDiverged` when ``phi`` stops being finite or
    leaves ``[-0.5, 1.5]`` (checked every ``check_every`` steps)."""
    model = FDModel(scene)
    dt, steps = scene.time.dt, scene.steps
    every = every or max(1, scene.output_every)
    D_pol = scene.model.polarity.D_pol if scene.model.alpha != 0.0 else 0.0
    if D_pol > 0.0 and rng is None:
        rng = np.random.default_rng(scene.seed)
    phi = np.array(phi0, dtype=np.float64)
    theta = np.array(theta0, dtype=np.float64)
    if phi.shape[-2:] != scene.domain.shape:
        raise ValueError(f"phi0 has grid {phi.shape[-2:]}, the scene's grid is {scene.domain.shape}")
    out = FDResult()
    Lx, Ly = scene.domain.size
    t0 = _time.perf_counter()
    for step in range(steps + 1):
        k1, g1, diag = model.rates(phi, theta)
        if step % every == 0 or step == steps:
            cx, cy = centre_of_mass(phi, Lx, Ly)
            for name, val in (("time", step * dt), ("phi", phi.copy()), ("theta", theta.copy()),
                              ("com_x", cx), ("com_y", cy), ("vel_x", diag.vx),
                              ("vel_y", diag.vy), ("area", diag.area), ("D_xx", diag.Dxx),
                              ("D_xy", diag.Dxy)):
                getattr(out, name).append(val)
            out.free_energy.append(model.free_energy(phi) if energy else math.nan)
        if step == steps:
            break
        if step % check_every == 0:
            lo, hi = float(phi.min()), float(phi.max())
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo < -0.5 or hi > 1.5:
                raise FDDiverged(f"FD run diverged at t = {step * dt:g} (phi in [{lo:.3g}, "
                                 f"{hi:.3g}]): reduce time.dt below {dt:g}")
        phi1 = phi + dt * k1
        k2, g2, _ = model.rates(phi1, theta + dt * g1)
        phi = phi + (0.5 * dt) * (k1 + k2)
        theta = theta + (0.5 * dt) * (g1 + g2)
        if D_pol > 0.0:
            theta = theta + D_pol * math.sqrt(dt) * rng.standard_normal(theta.shape[0])
        theta = wrap(theta)
    out.wall = _time.perf_counter() - t0
    out.steps = steps
    return out


def stable_dt_estimate(scene) -> float:
    """Linear stability bound of explicit Heun for the stiffest linear part: the
    Cahn-Hilliard diffusion ``2 gamma lam`` plus, for the sum of all fields, the
    adhesion ``2 omega lam (N-1)``, with the 5-point Laplacian's ``k^2 <= 8/h^2``."""
    m, n, h = scene.model, scene.cells.count, scene.domain.spacing
    D = 2.0 * m.lam * (m.gamma + m.omega * max(n - 1, 0))
    return 2.0 / (D * 8.0 / (h * h))


# ---------------------------------------------------------------------------------------
# output in the spectral solver's format

def write_netcdf(result: FDResult, scene, path) -> None:
    """The spectral solver's dataset layout (``phi(time, cell, y, x)``, per-cell series,
    ``free_energy``, parameters as attributes, ``scene_toml``)."""
    import netCDF4

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ny, nx = scene.domain.shape
    n = scene.cells.count
    h = scene.domain.spacing
    with netCDF4.Dataset(path, "w", format="NETCDF4") as ds:
        ds.createDimension("time", None)
        ds.createDimension("cell", n)
        ds.createDimension("y", ny)
        ds.createDimension("x", nx)
        t = ds.createVariable("time", "f8", ("time",))
        t.units, t.long_name = "simulation time", "time"
        t[:] = np.asarray(result.time)
        for name, num in (("x", nx), ("y", ny)):
            v = ds.createVariable(name, "f8", (name,))
            v[:] = np.arange(num) * h
            v.units = "simulation length"
        ds.createVariable("cell", "i4", ("cell",))[:] = np.arange(n)
        phi = ds.createVariable("phi", "f4", ("time", "cell", "y", "x"), zlib=True,
                                fill_value=np.nan)
        phi[:] = np.asarray(result.phi, dtype=np.float32)
        for name in ("com_x", "com_y", "vel_x", "vel_y", "theta", "area", "D_xx", "D_xy"):
            ds.createVariable(name, "f8", ("time", "cell"))[:] = np.asarray(getattr(result, name))
        ds.createVariable("free_energy", "f8", ("time",))[:] = np.asarray(result.free_energy)
        ds.title = f"finite-difference reference run of scene {scene.name!r}"
        ds.source = "validation/fd_reference.py (central differences, 5-point Laplacian, Heun)"
        ds.scene_toml = scene_mod.to_toml(scene)
        for key, val in scene_mod.flat_items(scene):
            if isinstance(val, bool):
                val = int(val)
            elif isinstance(val, tuple):
                val = np.asarray(val, dtype=float) if val and all(
                    isinstance(v, (int, float)) for v in val) else repr(val)
            ds.setncattr(key.replace(".", "_"), val)   # CF names: no dots, like the solver


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("scene")
    p.add_argument("--out", required=True)
    p.add_argument("--init", help=".npz with phi (cell, ny, nx) and theta (cell,)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    a = p.parse_args(argv)
    try:
        scene = scene_mod.load(a.scene, a.set)
    except scene_mod.SceneError as exc:
        sys.stderr.write(f"fd_reference: {exc}\n")
        return 2
    if a.init:
        data = np.load(a.init)
        phi0, theta0 = data["phi"], data["theta"]
    else:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _common import initial_fields   # the validation scenes' start
        phi0, theta0 = initial_fields(scene)
    try:
        res = run(scene, phi0, theta0, energy=True)
    except FDDiverged as exc:
        sys.stderr.write(f"fd_reference: {exc}\n")
        return 1
    write_netcdf(res, scene, a.out)
    print(f"wrote {a.out} ({res.steps} Heun steps of dt = {scene.time.dt:g}, {res.wall:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
