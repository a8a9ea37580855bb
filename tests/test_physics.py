"""Free-energy derivatives, the implicit/explicit split, shape and kinematics."""
import numpy as np
import pytest

from spectralcells import physics
from spectralcells.initial import disc_fields
from spectralcells.model import CellLayer
from spectralcells.scene import Model

PARAMS = dict(lam=1.5, gamma=0.055, kappa=0.4, mu=6.0, omega=0.005, R=4.0)
TERMS = {  # each term alone, then all together
    "cahn-hilliard": dict(kappa=0.0, mu=0.0, omega=0.0),
    "area": dict(gamma=1e-300, kappa=0.0, omega=0.0),
    "repulsion": dict(gamma=1e-300, mu=0.0, omega=0.0),
    "adhesion": dict(gamma=1e-300, mu=0.0, kappa=0.0),
    "all": {},
}


def overlapping_cells(grid):
    centres = [(10.0, 12.0), (15.5, 11.0), (12.5, 16.0)]
    return disc_fields(grid, centres, [4.0, 3.5, 4.5], 1.5)


@pytest.mark.parametrize("term", list(TERMS))
def test_functional_derivative_matches_numerical_derivative(grid, rng, term):
    p = dict(PARAMS, **TERMS[term])
    phi = overlapping_cells(grid)
    eta = grid.irfft2(grid.rfft2(rng.standard_normal(phi.shape)) * np.exp(-grid.k2))  # smooth
    dF = physics.dF_dphi(phi, grid, **p)
    analytic = np.sum(dF * eta) * grid.dA
    eps = 1e-4
    numeric = (physics.free_energy(phi + eps * eta, grid, **p)
               - physics.free_energy(phi - eps * eta, grid, **p)) / (2 * eps)
    assert abs(analytic) > 1e-8, "direction must probe the term"
    assert numeric == pytest.approx(analytic, rel=1e-6)


def test_split_into_implicit_and_explicit_parts_is_minus_dF(grid):
    """``L phih + N`` of the layer (no motion) is exactly ``-dF/dphi`` in Fourier space,
    for both treatments of adhesion."""
    phi = overlapping_cells(grid)
    phih = grid.rfft2(phi)
    p = dict(PARAMS)
    expected = -grid.rfft2(physics.dF_dphi(phi, grid, **p))
    m = Model(lam=p["lam"], gamma=p["gamma"], kappa=p["kappa"], mu=p["mu"], omega=p["omega"],
              zeta=0.0, alpha=0.0)
    for adhesion in ("implicit", "explicit"):
        layer = CellLayer(m, grid, 3, p["R"], adhesion=adhesion, advect="none")
        rates = layer.explicit(phih, np.zeros(3))
        total = layer.apply_L(phih) + rates.Nh
        assert np.allclose(total, expected, atol=1e-10 * np.abs(expected).max())


def test_rank_one_solve_equals_dense_solve(grid):
    m = Model(omega=0.02, gamma=0.05)
    layer = CellLayer(m, grid, 4, 4.0, adhesion="implicit")
    rhs = grid.rfft2(overlapping_cells(grid)[[0, 1, 2, 0]] + 0.1)
    a0, c0dt = 1.5, 0.7
    x = layer.solve(a0, c0dt, rhs)
    # the dense operator at one wavenumber
    j, k = 3, 5
    d = a0 + c0dt * layer.lin_diag[j, k]
    e = c0dt * layer.lin_rank1[j, k]
    A = d * np.eye(4) + e * np.ones((4, 4))
    assert np.allclose(x[:, j, k], np.linalg.solve(A, rhs[:, j, k]))
    assert np.allclose(a0 * x - c0dt * layer.apply_L(x), rhs)


def test_deformation_tensor_of_ellipse_points_along_long_axis(grid):
    X, Y = grid.meshgrid()
    a, b, ang = 6.0, 3.0, 0.4
    c, s = np.cos(ang), np.sin(ang)
    u = ((X - 16) * c + (Y - 12) * s) / a
    v = (-(X - 16) * s + (Y - 12) * c) / b
    phi = 0.5 * (1 - np.tanh((np.sqrt(u * u + v * v) - 1) * 3.0 / 1.5))[None]
    Dxx, Dxy = physics.deformation_tensor(grid.rfft2(phi), grid)
    phix, phiy = grid.grad(phi[0])
    assert Dxx[0] == pytest.approx(-0.5 * np.sum(phix ** 2 - phiy ** 2) * grid.dA, rel=1e-9)
    assert Dxy[0] == pytest.approx(-np.sum(phix * phiy) * grid.dA, rel=1e-9)
    axis = 0.5 * np.arctan2(Dxy[0], Dxx[0])
    assert axis == pytest.approx(ang, abs=0.02)
    # a circle has none
    circ = disc_fields(grid, [(16.0, 12.0)], [5.0], 1.5)
    Dc = physics.deformation_tensor(grid.rfft2(circ), grid)
    assert np.hypot(*Dc) < 1e-3 * np.hypot(Dxx[0], Dxy[0])


def test_active_force_is_divergence_of_stress(grid):
    phi = overlapping_cells(grid)
    phih = grid.rfft2(phi)
    Dxx, Dxy = physics.deformation_tensor(phih, grid)
    zeta = 0.03
    fxh, fyh = physics.active_force_hat(phih, Dxx, Dxy, zeta, grid)
    sxx = -zeta * np.einsum("i,ijk->jk", Dxx, phi)
    sxy = -zeta * np.einsum("i,ijk->jk", Dxy, phi)
    fx = grid.grad(sxx)[0] + grid.grad(sxy)[1]
    fy = grid.grad(sxy)[0] - grid.grad(sxx)[1]
    assert np.allclose(grid.irfft2(fxh), fx, atol=1e-12)
    assert np.allclose(grid.irfft2(fyh), fy, atol=1e-12)


def test_centre_of_mass_is_periodic_aware(grid):
    phi = disc_fields(grid, [(1.0, 23.0), (31.5, 12.0), (16.0, 0.0)], [4.0, 4.0, 4.0], 1.5)
    cx, cy = physics.centre_of_mass(grid.rfft2(phi), grid)
    assert np.allclose(cx, [1.0, 31.5, 16.0], atol=1e-6)
    assert np.allclose(physics.minimum_image(cy - np.array([23.0, 12.0, 0.0]), grid.Ly), 0,
                       atol=1e-6)


def test_areas_and_local_terms_vanish_where_expected(grid):
    phi = disc_fields(grid, [(16.0, 12.0)], [4.0], 1.5, profile="sharp")
    assert physics.areas(phi, grid.dA)[0] == pytest.approx(np.sum(phi) * grid.dA)
    assert np.all(physics.bulk_ch(phi, 0.055, 1.5) == 0.0)  # pure 0/1 is a double-well minimum
