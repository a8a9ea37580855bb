"""The fused kernels give the numbers of the plain NumPy expressions of physics.py
(to round-off), kernel by kernel and assembled into the layer and the integrator."""
import numpy as np
import pytest

from conftest import assert_close

pytest.importorskip("numba")

from spectralcells import kernels, physics  # noqa: E402
from spectralcells.grid import Grid  # noqa: E402
from spectralcells.initial import disc_fields  # noqa: E402
from spectralcells.model import CellLayer  # noqa: E402
from spectralcells.scene import Model  # noqa: E402
from spectralcells.timestepping import History, Integrator, get_scheme  # noqa: E402

UNSOLVED = (kernels._NO_SOLVE, False)   # the rhs kernels' last two arguments: no solve
CENTRES = [(10.0, 12.0), (15.5, 11.0), (12.5, 16.0), (25.0, 6.0), (3.0, 20.0)]
RADII = [4.0, 3.5, 4.5, 3.0, 4.0]


close = assert_close   # round-off: rtol 1e-12 unless a test says otherwise


@pytest.fixture
def fields(grid, rng):
    # overlapping discs plus small noise, so that no product vanishes by symmetry
    phi = disc_fields(grid, CENTRES, RADII, 1.5) + 0.01 * rng.standard_normal((5,) + grid.shape)
    phih = grid.drop_nyquist(grid.rfft2(phi))   # as the solver keeps them
    return grid.irfft2(phih), phih


def test_prepare_spectra_matches_parseval_and_stress_sums(grid, fields):
    phi, phih = fields
    n = phi.shape[0]
    scale = 1.0 / (grid.nx * grid.ny)
    w = grid.parseval_w
    phi_in = np.empty_like(phih)
    lap_in = np.empty_like(phih)
    sxx = np.empty(grid.fshape, complex)
    sxy = np.empty(grid.fshape, complex)
    Dxx, Dxy, area = np.empty(n), np.empty(n), np.empty(n)
    zeta = 0.03
    kernels.prepare_spectra(phih.view(float), scale, kernels.interleave(-scale * grid.k2),
                            kernels.interleave(w * (grid.kx ** 2 - grid.ky ** 2)),
                            kernels.interleave(w * grid.kx * grid.ky),
                            kernels.interleave(np.broadcast_to(w, grid.fshape)),
                            phi_in.view(float), lap_in.view(float), True, Dxx, Dxy, area,
                            sxx.view(float), sxy.view(float), -zeta, True)
    close(phi_in * grid.nx * grid.ny, phih)
    close(lap_in * grid.nx * grid.ny, -grid.k2 * phih)
    close(area, physics.areas(phi, grid.dA))
    ref_xx, ref_xy = physics.deformation_tensor(phih, grid)
    close(Dxx, ref_xx)
    close(Dxy, ref_xy)
    close(sxx, -zeta * np.einsum("i,ijk->jk", ref_xx, phih))
    close(sxy, -zeta * np.einsum("i,ijk->jk", ref_xy, phih))


def _terms(kappa=0.4, omega=0.005, n=5, **kw):
    from spectralcells.terms import Terms

    return Terms(Model(kappa=kappa, omega=omega), 4.0, n, **kw)


@pytest.mark.parametrize("omega", [0.005, 0.0])
def test_cell_sums_and_pressure_match_physics(grid, fields, omega):
    """The box is windows at origin 0: the scatter of the sums and the pressure from the
    pair terms' coefficients give physics.interaction_pressure (P by its definition)."""
    phi, _ = fields
    n = phi.shape[0]
    lap = grid.laplacian(phi)
    P = np.empty(grid.shape)
    z = np.zeros(n, np.int64)
    Dxx, Dxy = np.linspace(-1, 1, n), np.linspace(2, 3, n)
    Q, Q4, S, LS, T, SXX, SXY = kernels.cell_sums(phi, lap, z, z, np.arange(n), Dxx, Dxy,
                                                  True, True, True, *grid.shape)
    close(Q, np.sum(phi * phi, axis=0))
    close(LS, lap.sum(axis=0))
    close(SXX, np.einsum("i,ijk->jk", Dxx, phi))
    kernels.pressure(Q, Q4, S, LS, T, *_terms(omega=omega).pressure(), omega != 0.0, P)
    close(P, physics.interaction_pressure(phi, lap, 0.4, 1.5, omega))
    # without the pressure's sums (the pointwise formulation): the same Q, LS, SXX (to
    # round-off: the lean loop may fuse phi^2 into its sum)
    Q_, _, _, LS_, _, SXX_, _ = kernels.cell_sums(phi, lap, z, z, np.arange(n), Dxx, Dxy,
                                                  True, True, False, *grid.shape)
    for got, want in ((Q_, Q), (LS_, LS), (SXX_, SXX)):
        close(got, want)


@pytest.mark.parametrize("coupled", [True, False])
def test_local_rate_matches_physics(grid, fields, rng, coupled):
    phi, _ = fields
    n = phi.shape[0]
    g, lam, mu, kappa, R = 0.055, 1.5, 6.0, 0.4 if coupled else 0.0, 4.0
    area = physics.areas(phi, grid.dA)
    Q = np.sum(phi * phi, axis=0) if coupled else np.zeros(grid.shape)
    Gx, Gy = rng.standard_normal((2,) + grid.shape)
    rate = np.empty_like(phi)
    fx, fy = np.zeros(5), np.zeros(5)
    z = np.zeros(n, np.int64)
    terms = _terms(kappa=kappa, omega=0.0, implicit=("ch-gradient",))
    kernels.local_rate(phi, phi, z, z, np.arange(n), *terms.rate_coefficients(area), Q, Q,
                       Gx, Gy, coupled, grid.dA, rate, fx, fy, False, 0.0,
                       np.zeros((1, 1), np.int32), np.zeros((1, 1, 1), np.int32))
    expected = physics.bulk_ch(phi, g, lam) + physics.area_term(phi, area, mu, R)
    if coupled:
        expected += physics.repulsion_term(phi, Q, kappa, lam)
        close(fx, np.einsum("ijk,jk->i", phi, Gx) * grid.dA)
        close(fy, np.einsum("ijk,jk->i", phi, Gy) * grid.dA)
    else:
        assert not fx.any() and not fy.any()
    close(rate, -expected)


def test_shift_axpy_is_the_exact_translation(grid, fields, rng):
    _, phih = fields
    N = phih * (0.3 + 0.1j) + 0.01
    dx, dy = rng.uniform(-2, 2, 5), rng.uniform(-2, 2, 5)
    ex, ey = grid.shift_axes(dx, dy)
    E = grid.shift_factors(dx, dy)
    out = np.empty_like(phih)
    total = np.empty(grid.fshape, complex)
    kernels.shift_axpy(out, True, phih, 1.5, N, 0.25, ex, ey, True, total, False, *UNSOLVED)
    kernels.shift_axpy(out, False, phih, -0.5, N, 0.0, ex, ey, False, total, True, *UNSOLVED)
    expected = E * (1.5 * phih + 0.25 * N) - 0.5 * phih
    close(out, expected)
    close(total, expected.sum(axis=0))


@pytest.mark.parametrize("first", [True, False])
@pytest.mark.parametrize("move1", [True, False])
def test_carry_axpy_carries_the_level_and_adds_both_terms(grid, fields, rng, first, move1):
    """The kept level comes out as ``E u``, ``E N``, and the rhs is ``cu E u + cN E N +
    E1 (cu1 u1 + cN1 N1)``."""
    _, phih = fields
    N, u1, N1 = phih * (0.3 + 0.1j) + 0.01, 0.7 * phih - 0.02, phih * (0.1 - 0.2j)
    dx, dy = rng.uniform(-2, 2, 5), rng.uniform(-2, 2, 5)
    ex, ey = grid.shift_axes(dx, dy)
    E = grid.shift_factors(dx, dy)
    start = rng.standard_normal(phih.shape) + 1j * rng.standard_normal(phih.shape)
    u_out, N_out = np.empty_like(phih), np.empty_like(phih)
    out, total = start.copy(), np.empty(grid.fshape, complex)
    kernels.carry_axpy(out, first, phih, 1.5, N, 0.25, u_out, N_out, u1, -0.5, N1, 0.3,
                       move1, ex, ey, total, True, *UNSOLVED)
    close(u_out, E * phih)
    close(N_out, E * N)
    expected = ((0 if first else start) + E * (1.5 * phih + 0.25 * N)
                + (E if move1 else 1) * (-0.5 * u1 + 0.3 * N1))
    close(out, expected)
    close(total, expected.sum(axis=0))


@pytest.mark.parametrize("omega", [0.005, 0.0])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_step_solve_matches_layer_solve(grid, fields, omega, backend):
    """The step's solve on either backend (the operator of ``implicit_operator``) is the
    layer's reference solve with the Nyquist modes zeroed: a pass of its own with the
    rank-one coupling, the rhs's last pass without it."""
    _, phih = fields
    layer = CellLayer(Model(omega=omega), grid, 5, 4.0, kernels=backend)
    assert layer.ops.name == backend and layer.rank_one == (omega != 0.0)
    a0, c0dt = 1.5, 0.7
    expected = grid.drop_nyquist(layer.solve(a0, c0dt, phih))
    d, e = layer.implicit_operator(a0, c0dt)
    assert (e is not None) == layer.rank_one
    close(layer.ops.solve(phih.copy(), d, e), expected)
    if e is None:
        got, _ = layer.ops.combine([(phih.copy(), 1.0, None, 0.0, False)], None,
                                   diagonal=d)
        close(got, expected)


def test_advect_explicit_matches_gradient(grid, fields, rng):
    _, phih = fields
    vx, vy = rng.standard_normal(5), rng.standard_normal(5)
    Nh = np.ones_like(phih)
    kernels.advect_explicit(Nh, phih, grid.ikx[0].copy(), grid.iky[:, 0].copy(), vx, vy)
    close(Nh, 1 - (grid.ikx * vx[:, None, None] + grid.iky * vy[:, None, None]) * phih)


LAYERS = {  # the cell formulation in every combination the fused path handles
    "paper": ({}, {}),
    "explicit-adhesion": ({}, {"adhesion": "explicit"}),
    "translate": ({}, {"advect": "translate"}),
    "no-adhesion": ({"omega": 0.0}, {}),
    "no-repulsion": ({"kappa": 0.0}, {}),
    "passive": ({"zeta": 0.0, "alpha": 0.0}, {}),
    "one-cell": ({}, {"n": 1}),
}


@pytest.mark.parametrize("case", list(LAYERS))
def test_fused_layer_equals_numpy_layer(grid, fields, rng, case):
    mkw, lkw = LAYERS[case]
    phi, phih = fields
    n = lkw.pop("n", 5)
    phih = np.ascontiguousarray(phih[:n])
    model = Model(**dict({"zeta": 0.03}, **mkw))
    theta = rng.uniform(-np.pi, np.pi, n)
    kw = dict(adhesion="implicit", advect="explicit")
    kw.update(lkw)
    ref = CellLayer(model, grid, n, 4.0, kernels="numpy", **kw).explicit(phih, theta)
    fused_layer = CellLayer(model, grid, n, 4.0, kernels="numba", **kw)
    assert fused_layer.fused
    got = fused_layer.explicit(phih, theta)
    for key in ("Nh", "phi", "area", "vx", "vy", "vcx", "vcy"):
        close(getattr(got, key), getattr(ref, key), rtol=1e-11)
    # D is a sum of signed terms: compare on the scale of |D|
    Dref = np.hypot(ref.Dxx, ref.Dxy).max()
    assert np.abs(got.Dxx - ref.Dxx).max() < 1e-12 * Dref
    assert np.abs(got.Dxy - ref.Dxy).max() < 1e-12 * Dref


@pytest.mark.parametrize("scheme,translate,reuse", [
    ("sbdf1", True, False), ("sbdf2", True, False), ("sbdf1", False, False),
    ("sbdf2", False, False), ("sbdf1", True, True), ("sbdf1", False, True),
    ("cnab2", True, False), ("cnab2", False, False)])
def test_fused_step_equals_numpy_step(grid, fields, rng, scheme, translate, reuse):
    """One step routine, two backends: several steps, so the multistep history
    (carried into each new frame) is used; SBDF1's new level overwrites the old one,
    with (``reuse``) the rate buffer reused as Simulation sets it up; CNAB2 has the
    implicit operator on a past level, which must act before the translation (with
    implicit adhesion it couples the cells)."""
    _, phih = fields
    model = Model(zeta=0.03)
    theta = rng.uniform(-np.pi, np.pi, 5)
    advect = "translate" if translate else "explicit"
    runs = []
    for backend in ("numba", "numpy"):
        layer = CellLayer(model, grid, 5, 4.0, advect=advect, kernels=backend,
                          reuse_rate=reuse)
        assert layer.ops.name == backend and layer.rank_one
        integ = Integrator(get_scheme(scheme), layer, 0.5)
        assert integ.in_place == (scheme == "sbdf1")
        u, hist = phih.copy(), History()
        for _ in range(4):
            u = integ.step(hist, u, layer.explicit(u, theta))
        assert len(hist.levels) == get_scheme(scheme).stored_levels
        runs.append(u)
    close(runs[0], runs[1], rtol=1e-11)


def test_translation_is_the_displacement_extrapolated(grid, fields, rng):
    """The translation hook's shift is the step's displacement (second order: the
    velocity extrapolated to the step's midpoint); the step carries the level its
    history keeps by it (``E u``, ``E N``) and drops the older one; without translation
    there is no shift."""
    from spectralcells.timestepping import History, Integrator, Level, get_scheme

    _, phih = fields
    v0, v1 = rng.standard_normal((2, 5)), rng.standard_normal((2, 5))
    dt = 0.5
    dx, dy = dt * (1.5 * v0[0] - 0.5 * v1[0]), dt * (1.5 * v0[1] - 0.5 * v1[1])
    E = grid.shift_factors(dx, dy)
    for backend in ("numba", "numpy"):
        layer = CellLayer(Model(), grid, 5, 4.0, advect="translate", kernels=backend)
        levels = [Level(phih.copy(), 2 * phih, v0[0], v0[1]),
                  Level(3 * phih, 4 * phih, v1[0], v1[1])]
        shift = layer.translation(levels, 2, dt)
        if backend == "numba":       # the separable factors (exp(-i kx dx), exp(-i ky dy))
            shift = shift[1][:, :, None] * shift[0][:, None, :]
        close(shift, E)
        # a step: level n carried into the new frame, level n-1 dropped
        integ = Integrator(get_scheme("sbdf2"), layer, dt)
        rates = type("Rates", (), {"Nh": 2 * phih, "vx": v0[0], "vy": v0[1]})
        hist = History([Level(3 * phih, 4 * phih, v1[0], v1[1])])
        integ.step(hist, phih.copy(), rates)
        assert len(hist.levels) == 1
        close(hist.levels[0].uh, E * phih)
        close(hist.levels[0].Nh, E * 2 * phih)
        # the accuracy guard's step of 2 dt extrapolates at the step ratio 2
        d2 = layer.displacement(levels, 2, 2 * dt, ratio=2.0)
        close(d2[0], 2 * dt * (2.0 * v0[0] - 1.0 * v1[0]))
        still = CellLayer(Model(), grid, 5, 4.0, advect="explicit", kernels=backend)
        assert still.translation([Level(phih, phih, v0[0], v0[1])], 1, dt) is None


@pytest.mark.parametrize("velocity", ["cell", "local"])
def test_float32_fused_layer_agrees_with_float64_reference(fields, rng, velocity):
    """Single precision throughout the fused kernels (their coefficients cast to it)
    gives the double-precision reference to single-precision round-off."""
    g32 = Grid((32.0, 24.0), 1.0, planner="estimate", wisdom=False, dtype=np.float32)
    g64 = Grid((32.0, 24.0), 1.0, planner="estimate", wisdom=False)
    phi, _ = fields
    theta = rng.uniform(-np.pi, np.pi, 5)
    model = Model(zeta=0.03, alpha=0.05, omega=0.01, velocity=velocity)
    ref = CellLayer(model, g64, 5, 4.0, kernels="numpy").explicit(g64.rfft2(phi), theta)
    layer = CellLayer(model, g32, 5, 4.0, kernels="numba")
    got = layer.explicit(g32.rfft2(phi.astype(np.float32)), theta)
    assert got.Nh.dtype == np.complex64 and got.phi.dtype == np.float32
    close(got.Nh, ref.Nh, rtol=1e-5)
    close(got.vcx, ref.vcx, rtol=1e-4)
    close(got.area, ref.area, rtol=1e-6)


@pytest.mark.parametrize("n", [1, 5])
def test_fused_free_energy_matches_physics(n, grid):
    """Frame.free_energy's fused kernel gives physics.free_energy to round-off (every
    term on, from a real state: spectra with the Nyquist modes dropped)."""
    from conftest import make_scene
    from spectralcells.simulation import Frame, initial_state

    s = make_scene("", **{"domain.size": [32.0, 24.0], "cells.count": n, "cells.radius": 3.0,
                          "cells.relax": 2.0, "model.omega": 0.02})
    sim, st = initial_state(s)
    frame = Frame(st, sim.evaluate(st), sim)
    m = s.model
    want = physics.free_energy(frame.phi, sim.grid, m.lam, m.gamma, m.kappa, m.mu, m.omega,
                               s.cells.radius)
    assert frame.free_energy() == pytest.approx(want, rel=1e-11)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_guard_kernels_match_numpy(dtype):
    """The divergence guard's fused passes: extremes and the sum of phi^2 below 1/2 in
    one pass over the fields (NaN or Inf in a cell gives NaN extremes, as NumPy's min
    and max), the two spectral shells' powers in one over the spectra."""
    from spectralcells import guards

    rng = np.random.default_rng(3)
    phi = rng.uniform(-0.3, 1.3, (7, 16, 20)).astype(dtype)
    lo, hi, outside = guards.range_and_outside(phi)
    want_lo, want_hi = guards.phi_extremes(phi)
    np.testing.assert_array_equal(lo, want_lo)
    np.testing.assert_array_equal(hi, want_hi)
    p = phi.astype(np.float64)
    close(outside, np.einsum("ijk,ijk->i", p, np.where(p < 0.5, p, 0.0)), rtol=1e-12)
    phi[2, 3, 4], phi[5, 0, 0] = np.nan, -np.inf
    lo, hi, _ = guards.range_and_outside(phi)
    assert np.isnan(lo[[2, 5]]).all() and np.isnan(hi[[2, 5]]).all()
    assert np.isfinite(np.delete(lo, [2, 5])).all()

    g = Grid((20.0, 16.0), 1.0)
    shells = guards.spectral_shells(g)
    phih = np.fft.rfft2(p).astype(np.complex64 if dtype == np.float32 else np.complex128)
    q2 = phih.real.astype(float) ** 2 + phih.imag.astype(float) ** 2
    want = np.einsum("ijk,jk->i", q2, shells[1]) / np.einsum("ijk,jk->i", q2, shells[0])
    close(guards.grid_scale_ratio(phih, shells), want, rtol=1e-10)
