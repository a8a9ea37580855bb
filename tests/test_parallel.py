"""The fused kernels on several threads (``numerics.threads > 1``) give the serial
kernels' numbers: the sums over cells, partitioned by rows, bit for bit; per-cell
integrals, the layer and the step to round-off (a parallel kernel's sums may be
vectorised differently, FFTW's threaded plans may round differently)."""
import sys

import numpy as np
import pytest

from conftest import assert_close

pytest.importorskip("numba")

from spectralcells import kernels  # noqa: E402
from spectralcells.coupling import MAX_OVERLAP, THRESHOLD  # noqa: E402
from spectralcells.grid import Grid  # noqa: E402
from spectralcells.initial import disc_fields  # noqa: E402
from spectralcells.model import CellLayer  # noqa: E402
from spectralcells.scene import Model  # noqa: E402
from spectralcells.timestepping import History, Integrator, get_scheme  # noqa: E402
from spectralcells.windows import WindowLayer, Windows, window_grid  # noqa: E402

THREADS = 2
CENTRES = [(10.0, 12.0), (15.5, 11.0), (12.5, 16.0), (25.0, 6.0), (3.0, 22.0),
           (20.0, 25.0), (31.0, 30.0), (6.0, 3.0)]
RADII = [4.0, 3.5, 4.5, 3.0, 4.0, 3.5, 4.0, 3.0]


def test_one_thread_is_the_serial_module():
    k1, k2 = kernels.Kernels(1), kernels.Kernels(THREADS)
    assert not k1.parallel and k2.parallel
    grid = Grid((16.0, 16.0), 1.0, planner="estimate", wisdom=False)
    assert grid.backend("numba").kernels.parallel is False
    g2 = Grid((16.0, 16.0), 1.0, threads=THREADS, planner="estimate", wisdom=False)
    assert g2.backend("numba").kernels.parallel is True


def _crowd(rng, n=40, box=(24, 28), window=12):
    """``n`` windows of ``window`` points on a ``box``: most at one origin (every one of
    them adds to the same points), the rest spread out and wrapping at the edges."""
    NY, NX = box
    phi = rng.uniform(0.0, 1.0, (n, window, window))
    phi[:, ::3, ::2] = 0.0      # points below the cover's threshold too
    origin = np.zeros((n, 2), np.int64)
    origin[:n // 2] = (NY - 5, NX - 3)             # wraps in both directions
    origin[n // 2:, 0] = rng.integers(0, NY, n - n // 2)
    origin[n // 2:, 1] = rng.integers(0, NX, n - n // 2)
    return phi, origin


@pytest.mark.parametrize("geometry", ["box", "windows"])
def test_parallel_scatter_and_cover_equal_serial_bit_for_bit(rng, geometry):
    """Many cells over the same points: a scatter or a cover whose threads wrote the same
    box point would lose terms (or mix the cells' order) in some of the repeats."""
    if geometry == "windows":
        phi, origin = _crowd(rng)
        NY, NX = 24, 28
        oy, ox = np.ascontiguousarray(origin[:, 0]), np.ascontiguousarray(origin[:, 1])
        order = rng.permutation(len(phi))
    else:
        NY, NX = 20, 18
        phi = rng.uniform(0.0, 1.0, (30, NY, NX))
        oy = ox = np.zeros(30, np.int64)
        order = np.arange(30)
    n = len(phi)
    lap = rng.standard_normal(phi.shape)
    Dxx, Dxy = rng.standard_normal(n), rng.standard_normal(n)
    par = kernels.Kernels(THREADS)
    ref = kernels.cell_sums(phi, lap, oy, ox, order, Dxx, Dxy, True, True, True, NY, NX)
    ref_local = kernels.cell_sums(phi, lap, oy, ox, order, Dxx, Dxy, True, True, False,
                                  NY, NX)
    poly = rng.standard_normal((n, 4))
    G = rng.standard_normal((2, NY, NX))

    def rate(k, cover=True):
        cnt = np.zeros((NY, NX), np.int32)
        occ = np.full((NY, NX, MAX_OVERLAP), -7, np.int32)
        out, fx, fy = np.empty_like(phi), np.zeros(n), np.zeros(n)
        dropped = k.local_rate(phi, lap, oy, ox, order, poly, 0.3, 0.2, 0.1, ref[0],
                               ref[3], G[0], G[1], True, 1.0, out, fx, fy, cover,
                               THRESHOLD, cnt, occ)
        # entries beyond cnt are stale by design: compare the listed ones
        listed = np.where(np.arange(MAX_OVERLAP) < cnt[..., None], occ, -1)
        return out, fx, fy, dropped, cnt, listed

    want = rate(kernels.Kernels(1))
    assert want[3] > 0 and want[4].max() == MAX_OVERLAP   # the cover's overflow is hit
    for _ in range(10):
        got = par.cell_sums(phi, lap, oy, ox, order, Dxx, Dxy, True, True, True, NY, NX)
        for a, b in zip(got, ref):
            assert np.array_equal(a, b)
        got = par.cell_sums(phi, lap, oy, ox, order, Dxx, Dxy, True, True, False, NY, NX)
        for a, b in zip(got, ref_local):
            assert np.array_equal(a, b)
        r = rate(par)
        for a, b in zip(r[3:], want[3:]):      # the cover, bit for bit
            assert np.array_equal(a, b)
        for a, b in zip(r[:3], want[:3]):      # per-cell sums: round-off
            assert_close(a, b)


@pytest.mark.parametrize("geometry", ["box", "windows"])
def test_parallel_pair_stiffness_lists_the_serial_pairs(rng, geometry):
    """The implicit coupling's pair terms summed per band of rows on two threads: the
    serial pass's pairs in its order (first meeting), their terms to round-off, the
    buffers' overflow told alike, and the work arrays left clean for the next call."""
    if geometry == "windows":
        phi, origin = _crowd(rng)
        NY, NX = 24, 28
    else:
        NY, NX = 20, 18
        phi = rng.uniform(0.0, 1.0, (30, NY, NX))
        phi[:, ::3, ::2] = 0.0
        origin = np.zeros((30, 2), np.int64)
    n = len(phi)
    oy, ox = np.ascontiguousarray(origin[:, 0]), np.ascontiguousarray(origin[:, 1])
    cnt = np.zeros((NY, NX), np.int32)
    occ = np.zeros((NY, NX, MAX_OVERLAP), np.int32)
    kernels._cover_bands(phi, oy, ox, rng.permutation(n), THRESHOLD, cnt, occ, 1)

    def pairs(k, cap=16 * n):
        slot = np.full((n, n), -1, np.int32)
        pa, pb, T = np.zeros(cap, np.int64), np.zeros(cap, np.int64), np.zeros((cap, 3))
        npair = k.pair_stiffness(phi, cnt, occ, 0.7, 1.0, 1.0, slot, pa, pb, T, oy, ox)
        assert (slot == -1).all()
        return npair, pa[:npair], pb[:npair], T[:npair]

    want = pairs(kernels.Kernels(1))
    assert want[0] > n                           # many pairs, many met in both bands
    par = kernels.Kernels(THREADS)
    for _ in range(3):
        got = pairs(par)
        assert got[0] == want[0]
        assert np.array_equal(got[1], want[1]) and np.array_equal(got[2], want[2])
        assert_close(got[3], want[3], 1e-12)
    assert pairs(kernels.Kernels(1), cap=5)[0] == pairs(par, cap=5)[0] == -1


def test_parallel_pair_stiffness_with_more_partners_than_a_band_lists_is_serial(rng):
    """One cell under 29 others, all in the first band of rows (more partners than
    BAND_PARTNERS): the bands hand the pass to the serial kernel, whose numbers come
    back bit for bit."""
    NY, NX = 40, 18
    phi = np.zeros((30, NY, NX))
    phi[0] = 0.5
    for i in range(1, 30):
        y, x = divmod(i - 1, 6)
        phi[i, 2 * y:2 * y + 2, 3 * x:3 * x + 2] = rng.uniform(0.2, 1.0, (2, 2))
    origin = np.zeros(30, np.int64)
    cnt = np.zeros((NY, NX), np.int32)
    occ = np.zeros((NY, NX, MAX_OVERLAP), np.int32)
    kernels.cover_points(phi, THRESHOLD, cnt, occ)
    assert kernels.BAND_PARTNERS < 29
    got = []
    for k in (kernels.Kernels(1), kernels.Kernels(THREADS)):
        slot = np.full((30, 30), -1, np.int32)
        pa, pb, T = np.zeros(64, np.int64), np.zeros(64, np.int64), np.zeros((64, 3))
        npair = k.pair_stiffness(phi, cnt, occ, 0.7, 1.0, 1.0, slot, pa, pb, T, origin,
                                 origin)
        got.append((npair, pa[:npair], pb[:npair], T[:npair]))
    assert got[0][0] == 29 and (got[0][1] == 0).all()
    for a, b in zip(*got):
        assert np.array_equal(a, b)


def test_parallel_sums_over_cells_in_fourier_space_equal_serial(rng):
    """The rank-one solve's total and the box's active-stress spectra: sums over all
    cells at every wavenumber."""
    n, ny, nk = 50, 12, 7
    u = rng.standard_normal((n, ny, nk)) + 1j * rng.standard_normal((n, ny, nk))
    N = rng.standard_normal((n, ny, nk)) + 1j * rng.standard_normal((n, ny, nk))
    ex = np.exp(1j * rng.uniform(0, 6, (n, nk)))
    ey = np.exp(1j * rng.uniform(0, 6, (n, ny)))
    par, ser = kernels.Kernels(THREADS), kernels.Kernels(1)
    inv_d = 1.0 / (1.0 + rng.uniform(0, 3, (ny, nk)))
    for shift, solve in ((True, None), (False, None), (True, inv_d)):
        total_too = solve is None       # the sum over cells is the rank-one solve's
        outs = []
        for k in (ser, par):
            out, total = np.empty_like(u), np.zeros((ny, nk), complex)
            k.shift_axpy(out, True, u, 0.7, N, 0.3, ex, ey, shift, total, total_too, solve)
            v, total2 = u.copy(), np.zeros((ny, nk), complex)
            k.shift_axpy_inplace(v, 0.7, N, 0.3, ex, ey, shift, total2, total_too, solve)
            w, total3 = np.empty_like(u), np.zeros((ny, nk), complex)
            w_u, w_N = np.empty_like(u), np.empty_like(u)
            k.carry_axpy(w, True, u, 0.7, N, 0.3, w_u, w_N, N, -0.2, u, 0.1, shift, ex, ey,
                         total3, total_too, solve)
            outs.append((out, total, v, total2, w, total3, w_u, w_N))
        for a, b in zip(*outs):
            assert np.array_equal(a, b)
    a = u.view(float)
    tab = rng.standard_normal((ny, 2 * nk))
    res = []
    for k in (ser, par):
        r = [np.empty_like(a), np.empty_like(a), np.empty(n), np.empty(n), np.empty(n),
             np.empty((ny, 2 * nk)), np.empty((ny, 2 * nk))]
        k.prepare_spectra(a, 0.5, tab, tab, tab, tab, r[0], r[1], True, r[2], r[3], r[4],
                          r[5], r[6], -0.03, True)
        res.append(r)
    for i, (x, y) in enumerate(zip(*res)):
        if i >= 2:   # per-cell sums (vectorised differently), and the stress from them
            assert_close(x, y)
        else:
            assert np.array_equal(x, y)
    # the stress spectra as a sum over cells of the same D: bit for bit
    sxx, sxy = np.empty((ny, 2 * nk)), np.empty((ny, 2 * nk))
    kernels._stress_rows(a, res[0][2], res[0][3], -0.03, sxx, sxy)
    assert np.array_equal(sxx, res[0][5]) and np.array_equal(sxy, res[0][6])


def _layer(geometry, velocity, threads, dtype=np.float64, rng_seed=3):
    rng = np.random.default_rng(rng_seed)
    model = Model(alpha=0.05, zeta=0.03, omega=0.005, velocity=velocity)
    grid = Grid((36.0, 34.0), 1.0, threads=threads, planner="estimate", wisdom=False,
                dtype=dtype)
    n = len(CENTRES)
    if geometry == "box":
        phi = disc_fields(grid, CENTRES, RADII, 1.5)
        phi = phi + 0.005 * rng.standard_normal(phi.shape)
        layer = CellLayer(model, grid, n, 4.0, kernels="numba", coupling="implicit", dt=0.5,
                          advect="translate" if velocity == "cell" else "explicit")
        return layer, grid.drop_nyquist(grid.rfft2(phi)), None
    cg = window_grid(grid, 16.0)
    phi, origin = Windows(grid, cg).discs(CENTRES, RADII, 1.5)
    phi = (phi + 0.005 * rng.standard_normal(phi.shape)).astype(dtype)
    layer = WindowLayer(model, grid, cg, n, 4.0, kernels="numba", coupling="implicit",
                        dt=0.5, advect="translate" if velocity == "cell" else "explicit")
    return layer, cg.drop_nyquist(cg.rfft2(phi)), origin


@pytest.mark.parametrize("geometry,velocity,dtype", [
    ("box", "cell", np.float64), ("box", "local", np.float64),
    ("windows", "cell", np.float64), ("windows", "local", np.float64),
    ("windows", "cell", np.float32)])
def test_parallel_layer_and_step_equal_serial(geometry, velocity, dtype):
    """The explicit rates and three SBDF1 steps on two threads against one, both
    geometries, both velocity formulations (and single precision on windows)."""
    theta = np.random.default_rng(5).uniform(-np.pi, np.pi, len(CENTRES))
    rtol = 1e-12 if dtype == np.float64 else 1e-5
    runs = []
    for threads in (1, THREADS):
        layer, phih, origin = _layer(geometry, velocity, threads, dtype)
        assert layer.ops.kernels.parallel == (threads > 1)
        rates = layer.explicit(phih.copy(), theta, None, origin)
        integ = Integrator(get_scheme("sbdf1"), layer, 0.5)
        u, hist, v = phih.copy(), History(), None
        for _ in range(3):
            r = layer.explicit(u, theta, v, origin)
            v = None if r.vx is None else np.array([r.vx, r.vy])
            u = integ.step(hist, u, r)
        runs.append((rates, u))
    (r1, u1), (r2, u2) = runs
    for key in ("Nh", "phi", "area", "vcx", "vcy"):
        assert_close(getattr(r2, key), getattr(r1, key), rtol)
    if velocity == "cell":
        assert_close(r2.vx, r1.vx, rtol)
        assert_close(r2.vy, r1.vy, rtol)
    assert_close(u2, u1, rtol)


@pytest.mark.parametrize("threads", [1, THREADS])
def test_backend_shift_factors_are_the_grids(threads, rng):
    """The translation's factors from the kernel: NumPy's complex exponential, to the
    rounding of the kernel's powers of one factor per cell (about ``|m|`` errors of
    the last bit for wavenumber ``m``)."""
    g = Grid((24.0, 20.0), 1.0, threads=threads, planner="estimate", wisdom=False)
    dx, dy = 3.0 * rng.standard_normal(40), 3.0 * rng.standard_normal(40)
    got, want = g.backend("numba").shift(dx, dy), g.shift_axes(dx, dy)
    for a, b in zip(got, want):
        assert a.shape == b.shape and a.dtype == b.dtype
        assert np.abs(a - b).max() <= 2e-14


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_gradient_inputs_are_numpys_products(dtype, rng):
    """The inputs of the gradients' inverse transforms (velocity = "local"): NumPy's
    ``phih * i k / (nx ny)``, on one thread and on several."""
    g = Grid((20.0, 18.0), 1.0, planner="estimate", wisdom=False, dtype=dtype)
    phih = (rng.standard_normal((6,) + g.fshape)
            + 1j * rng.standard_normal((6,) + g.fshape)).astype(g.cdtype)
    scale = 1.0 / (g.nx * g.ny)
    ikx = (g.ikx[0] * scale).astype(g.cdtype)
    iky = (g.iky[:, 0] * scale).astype(g.cdtype)[:, None]
    for k in (kernels.Kernels(1), kernels.Kernels(THREADS)):
        gx, gy = np.empty_like(phih), np.empty_like(phih)
        k.gradient_inputs(phih.view(g.dtype), np.ascontiguousarray(ikx.imag),
                          np.ascontiguousarray(iky[:, 0].imag), gx.view(g.dtype),
                          gy.view(g.dtype))
        assert np.array_equal(gx, phih * ikx) and np.array_equal(gy, phih * iky)


def _child(code, **env_over):
    """``code`` run in a fresh interpreter with ``env_over`` (``None``: unset); its
    stdout."""
    import os
    import subprocess
    import sys

    env = dict(os.environ)
    for k, v in env_over.items():
        env.pop(k, None)
        if v is not None:
            env[k] = v
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True).stdout.strip()


def _libgomp() -> bool:
    """Whether the system's GNU OpenMP runtime can be loaded (the shared runtime's
    condition, besides pyFFTW not being imported first)."""
    import ctypes

    try:
        ctypes.CDLL("libgomp.so.1")
    except OSError:
        return False
    return True


HAVE_LIBGOMP = _libgomp()
SHARED = None if HAVE_LIBGOMP else "0"


@pytest.mark.parametrize("shared, given, expected", [
    (SHARED, None, "100000" if SHARED is None else "10000"), ("0", None, "10000"),
    (SHARED, "123", "123"), ("0", "123", "123")])
def test_openmp_spin_follows_the_runtimes_unless_the_user_sets_it(shared, given, expected):
    """pyFFTW's and numba's OpenMP runtimes read GOMP_SPINCOUNT when they load: with
    one runtime for both (the package's default on Linux) the threads may spin between
    the step's passes; with two (``SPECTRALCELLS_SHARED_OPENMP=0``) the spin is short,
    so that one pool's spinning does not take the cores the other needs
    (docs/performance.md, "Threads"); a user's own value is left alone."""
    # what GOMP_SPINCOUNT holds at the moment pyFFTW (and its OpenMP runtime) loads
    code = "\n".join([
        "import importlib.abc, os, sys",
        "seen = []",
        "class Spy(importlib.abc.MetaPathFinder):",
        "    def find_spec(self, name, path, target=None):",
        "        if name == 'pyfftw':",
        "            seen.append(os.environ.get('GOMP_SPINCOUNT'))",
        "sys.meta_path.insert(0, Spy())",
        "import spectralcells.grid",
        "print(seen[0] if seen else 'pyfftw not imported')"])
    assert _child(code, GOMP_SPINCOUNT=given, SPECTRALCELLS_SHARED_OPENMP=shared) == expected


@pytest.mark.skipif(not (HAVE_LIBGOMP and sys.platform.startswith("linux")),
                    reason="libgomp.so.1, /proc")
@pytest.mark.skipif(not kernels.AVAILABLE, reason="numba")
def test_fftw_and_numba_share_one_pool_of_threads():
    """With the shared runtime FFTW's threads are numba's: a process that ran a
    two-thread transform and a two-thread kernel has one thread fewer than with two
    runtimes (each runtime's pool keeps a worker)."""
    code = "\n".join([
        "import os, numpy as np, numba, spectralcells",
        "from spectralcells.grid import Grid",
        "from spectralcells import kernels",
        "g = Grid((32, 32), 1.0, threads=2)",
        "p = g.new_plan(64, False)",
        "k = kernels.Kernels(2)",
        "a = np.zeros((64, 32, 17), np.complex128)",
        "for _ in range(3):",
        "    p.execute()",
        "    k.solve_rank1(a, np.ones((32, 17)), np.ones((32, 17)), a[0], False, -1, -1)",
        "print(spectralcells.SHARED_OPENMP, len(os.listdir('/proc/self/task')))"])
    shared, n_shared = _child(code, SPECTRALCELLS_SHARED_OPENMP=None).split()
    separate, n_separate = _child(code, SPECTRALCELLS_SHARED_OPENMP="0").split()
    assert (shared, separate) == ("True", "False")
    assert int(n_shared) == int(n_separate) - 1


def test_a_threaded_run_without_the_shared_runtime_is_told(monkeypatch):
    """A run on several threads whose FFTW and numba use two OpenMP runtimes gets a
    warning that says why threads gain less; one thread, or the shared runtime, none."""
    import spectralcells
    from conftest import make_scene
    from spectralcells.runner import _thread_warnings

    two = make_scene("", **{"numerics.threads": 2})
    monkeypatch.setattr(spectralcells, "SHARED_OPENMP", False)
    (line,) = _thread_warnings(two)
    assert "two OpenMP runtimes" in line and "SPECTRALCELLS_SHARED_OPENMP" in line
    assert _thread_warnings(make_scene("", **{"numerics.threads": 1})) == []
    monkeypatch.setattr(spectralcells, "SHARED_OPENMP", True)
    assert _thread_warnings(two) == []
