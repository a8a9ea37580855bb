"""Each term of the model is declared once (spectralcells.terms): its coefficients
reach the fused kernels and the NumPy reference alike, so a new term is one
declaration. A toy term defined here, in the test only, changes the explicit rate as
its NumPy reference says on both backends and both geometries, with no edit of
spectralcells/kernels.py."""
import ast
from pathlib import Path

import numpy as np
import pytest

from conftest import assert_close
from spectralcells import physics, terms
from spectralcells.grid import Grid
from spectralcells.initial import disc_fields
from spectralcells.model import CellLayer
from spectralcells.scene import Model
from spectralcells.windows import WindowLayer, Windows, window_grid

CENTRES = [(10.0, 12.0), (15.5, 11.0), (12.5, 16.0), (25.0, 6.0), (3.0, 22.0)]
RADII = [4.0, 3.5, 4.5, 3.0, 4.0]
KERNELS = Path(__file__).resolve().parents[1] / "spectralcells" / "kernels.py"


class Wetting(terms.Term):
    """A toy substrate energy ``F = sum_i (c_i/3) int phi_i^3`` with a per-cell strength
    ``c_i = c A_i/(pi R^2)``: ``dF/dphi_i = c_i phi_i^2``. Not part of the model."""

    name = "wetting"

    def __init__(self, c, R):
        self.c, self.a0 = c, np.pi * R * R

    def strength(self, area):
        return self.c * np.asarray(area) / self.a0

    def pointwise(self, area):
        poly = np.zeros((len(area), terms.NPOLY))
        poly[:, 2] = self.strength(area)
        return terms.Pointwise(poly=poly)

    def reference(self, f):
        return self.strength(f.area)[:, None, None] * f.phi ** 2


def _fields(velocity, windowed, rng):
    grid = Grid((30.0, 30.0), 1.0, planner="estimate", wisdom=False)
    phi = disc_fields(grid, CENTRES, RADII, 1.5) + 0.005 * rng.standard_normal((5, 30, 30))
    phih = grid.drop_nyquist(grid.rfft2(phi))
    model = Model(alpha=0.05, zeta=0.03, omega=0.005, velocity=velocity)
    if not windowed:
        return model, grid, None, phih, None

    cg = window_grid(grid, 20.0)
    W = Windows(grid, cg)
    cx, cy = physics.centre_of_mass(phih, grid)
    origin = W.origins_for(cx, cy)
    return model, grid, cg, cg.drop_nyquist(cg.rfft2(W.cut(grid.irfft2(phih), origin))), origin


def _layer(model, grid, cg, kernels, extra):
    advect = "explicit" if model.velocity == "local" else "none"
    if cg is None:
        return CellLayer(model, grid, 5, 4.0, kernels=kernels, advect=advect,
                         extra_terms=extra)
    return WindowLayer(model, grid, cg, 5, 4.0, kernels=kernels, advect=advect,
                       coupling="explicit", extra_terms=extra)


@pytest.mark.parametrize("windowed", [False, True])
@pytest.mark.parametrize("velocity", ["cell", "local"])
@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_a_new_pointwise_term_changes_the_rate_as_its_reference_says(kernels, velocity,
                                                                     windowed, rng):
    """``rate_with - rate_without = -dF_toy`` in the cell formulation (the toy term is
    not a pair term: it moves no cell), and ``-dF_toy (1 + |grad phi|^2/xi)`` in the
    pointwise one, where ``dF/dphi_i`` also drives the velocity ``v_i = dF grad phi_i/xi
    + ...`` (eq. 2)."""
    if kernels == "numba":
        pytest.importorskip("numba")
    model, grid, cg, phih, origin = _fields(velocity, windowed, rng)
    g = cg or grid
    theta = rng.uniform(-np.pi, np.pi, 5)
    toy = Wetting(0.02, 4.0)
    with_toy = _layer(model, grid, cg, kernels, [toy])
    assert with_toy.fused == (kernels == "numba")
    got = with_toy.explicit(phih.copy(), theta, None, origin)
    base = _layer(model, grid, cg, kernels, []).explicit(phih.copy(), theta, None, origin)
    phi = g.irfft2(phih)
    dF = toy.reference(terms.Fields(phi=phi, area=physics.areas(phi, g.dA)))
    assert np.abs(dF).max() > 1e-3
    want = -dF
    if velocity == "local":
        grad2 = g.irfft2(g.ikx * phih) ** 2 + g.irfft2(g.iky * phih) ** 2
        want = -dF * (1.0 + grad2 / model.xi)
    else:
        assert_close(got.vx, base.vx)
    assert_close(g.irfft2(got.Nh - base.Nh), want, rtol=1e-10)


def test_terms_declare_the_model_and_the_implicit_operator():
    """The declared terms add up to physics.dF_dphi (the module docstring's
    derivative), and their implicit multipliers to the layer's operator: ``2 lam k^2
    ((gamma - omega) phih_i + omega sum_j phih_j)`` with adhesion implicit."""
    m = Model()
    grid = Grid((30.0, 30.0), 1.0, planner="estimate", wisdom=False)
    layer = CellLayer(m, grid, 5, 4.0)
    assert_close(layer.lin_diag, 2 * m.lam * grid.k2 * (m.gamma - m.omega))
    assert_close(layer.lin_rank1, 2 * m.lam * grid.k2 * m.omega)
    T = layer.terms
    assert T.implicit_names == {"ch-gradient", "adhesion"}
    # the pressure's coefficients follow from the pair terms' pointwise ones
    c_rep, c_adh = 2 * m.kappa / m.lam, 2 * m.omega * m.lam
    assert np.allclose(T.pressure(), (c_rep, -c_rep, -c_adh, c_adh), rtol=1e-15)
    explicit = CellLayer(m, grid, 5, 4.0, adhesion="explicit").terms
    assert explicit.implicit_multipliers() == (2 * m.gamma * m.lam, 0.0)


def test_a_pair_term_outside_the_pressure_form_is_refused():
    class Odd(terms.Term):
        name, interaction = "odd", True

        def pointwise(self, area):
            return terms.Pointwise(poly=np.array([0.0, 1.0, 0.0, 0.0]))

    with pytest.raises(ValueError, match="pair term"):
        terms.Terms(Model(), 4.0, 5, extra=[Odd()])


def test_the_explicit_kernels_name_no_model_parameter():
    """The fused passes take coefficients, not parameters: no ``gamma``, ``lam``,
    ``kappa``, ``mu``, ``omega``, ``zeta``, ``alpha`` or ``R`` in their arguments or
    bodies."""
    params = {"gamma", "lam", "kappa", "mu", "omega", "zeta", "alpha", "R", "xi"}
    passes = {"prepare_spectra", "cell_sums", "pressure", "local_rate",
              "local_rate_pointwise"}
    tree = ast.parse(KERNELS.read_text())
    seen = set()
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name in passes:
            seen.add(node.name)
            names = {a.arg for a in node.args.args}
            names |= {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
            assert not names & params, (node.name, names & params)
    assert seen == passes


def test_the_active_stress_reference_on_real_fields_equals_its_sum_on_the_spectra():
    """The NumPy reference of the active stress scatters ``D_i phi_i`` onto the box; on
    the box, where every cell is on one set of wavenumbers, the same sum is taken on the
    spectra (physics.active_force_hat): the two agree to round-off, and the advection's
    references reduce to their definitions."""
    rng = np.random.default_rng(3)
    model, grid, _, phih, _ = _fields("cell", False, rng)
    phi = grid.irfft2(phih)
    Dxx, Dxy = physics.deformation_tensor(phih, grid)
    s = terms.ActiveStress(model.zeta)
    sh = s.reference_hat(phi, Dxx, Dxy, lambda a: a.sum(axis=0), grid)
    assert_close(sh, np.stack(s.spectra(phih, Dxx, Dxy)))
    vx, vy = rng.standard_normal(5), rng.standard_normal(5)
    rigid = grid.irfft2(terms.Advection.rigid(phih, vx, vy, grid))
    gx, gy = grid.irfft2(grid.ikx * phih), grid.irfft2(grid.iky * phih)
    assert_close(rigid, vx[:, None, None] * gx + vy[:, None, None] * gy)
    adv = terms.Advection(terms.Friction(2.0))
    polar = terms.PolarForce(0.1).reference(phi, vx, vy)
    dF = rng.standard_normal(phi.shape)
    v = ((dF * gx + polar[0]) * gx + (dF * gy + polar[1]) * gy) / 2.0
    assert_close(adv.pointwise(dF, gx, gy, phi, polar), v)


def test_bulk_value_balances_the_double_well_and_the_area_constraint():
    """``terms.bulk_value``: a uniform field at the bulk value of a cell of area ``A_i``
    has ``dF/dphi = 0`` under the double well and the area constraint (their own NumPy
    references); 1 at or above the target area; 1.5 near 38 % of it at the paper's
    parameters, the squeezing the range check allows for."""
    gamma, lam, mu, R = 0.055, 1.5, 6.0, 4.0
    a0 = np.pi * R * R
    area = a0 * np.array([0.2, 0.38, 0.5, 0.8, 1.0, 1.2])
    phi_b = terms.bulk_value(gamma, lam, mu, R, area)
    f = terms.Fields(phi=phi_b[:, None, None] * np.ones((1, 2, 2)), area=area)
    dF = terms.CahnHilliardBulk(gamma, lam).reference(f) + terms.Area(mu, R).reference(f)
    assert np.abs(dF[:4]).max() < 1e-14
    assert np.all(phi_b[4:] == 1.0) and np.all(np.diff(phi_b) <= 0)
    assert abs(phi_b[1] - 1.5) < 0.01 and abs(phi_b[2] - 1.435) < 0.01
