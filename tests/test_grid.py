"""Spectral operators are exact on trigonometric fields."""
import numpy as np
import pytest

from spectralcells.grid import Grid


@pytest.mark.parametrize("size,h", [((32.0, 24.0), 1.0), ((10.0, 15.0), 0.5), ((9.0, 7.0), 1.0)])
def test_derivatives_exact_for_trig_fields(size, h):
    g = Grid(size, h, planner="estimate", wisdom=False)
    X, Y = g.meshgrid()
    a, b = 2 * np.pi * 3 / g.Lx, 2 * np.pi * 2 / g.Ly
    f = np.sin(a * X + 0.3) * np.cos(b * Y - 1.1)
    fx, fy = g.grad(f)
    assert np.allclose(fx, a * np.cos(a * X + 0.3) * np.cos(b * Y - 1.1), atol=1e-12)
    assert np.allclose(fy, -b * np.sin(a * X + 0.3) * np.sin(b * Y - 1.1), atol=1e-12)
    assert np.allclose(g.laplacian(f), -(a * a + b * b) * f, atol=1e-11)


def test_batched_transform_roundtrip_and_batch_independence(grid, rng):
    f = rng.standard_normal((5,) + grid.shape)
    fh = grid.rfft2(f)
    assert np.allclose(grid.irfft2(fh), f, atol=1e-13)
    # each field of the batch transforms as on its own
    assert np.allclose(fh[3], np.fft.rfft2(f[3]), atol=1e-10)
    before = fh.copy()
    grid.irfft2(fh)
    assert np.array_equal(fh, before), "inverse transform must not destroy its input"


def test_parseval_matches_real_space_products(grid, rng):
    # smooth random fields (no Nyquist content matters for the first derivatives)
    f = rng.standard_normal((3,) + grid.shape)
    fh = grid.rfft2(f)
    fx, fy = grid.irfft2(grid.ikx * fh), grid.irfft2(grid.iky * fh)
    got = grid.parseval(grid.ikx * fh, grid.iky * fh)
    assert np.allclose(got, np.sum(fx * fy, axis=(1, 2)) * grid.dA, rtol=1e-10)
    assert np.allclose(grid.parseval(fh, fh), np.sum(f * f, axis=(1, 2)) * grid.dA, rtol=1e-12)


def test_shift_factors_translate_by_grid_points(grid, rng):
    fh = grid.drop_nyquist(grid.rfft2(rng.standard_normal((2,) + grid.shape)))
    f = grid.irfft2(fh)
    E = grid.shift_factors(np.array([3.0, -2.0]), np.array([1.0, 5.0]))
    moved = grid.irfft2(fh * E)
    assert np.allclose(moved[0], np.roll(f[0], (1, 3), axis=(0, 1)), atol=1e-12)
    assert np.allclose(moved[1], np.roll(f[1], (5, -2), axis=(0, 1)), atol=1e-12)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_box_transforms_are_the_grids_and_reuse_their_arrays(dtype):
    """The planned box transforms give the grid's transforms to round-off and write the
    same arrays at every call (nothing allocated per step)."""
    from spectralcells.grid import BoxTransforms

    g = Grid((30.0, 24.0), 1.0, planner="estimate", wisdom=False, dtype=dtype)
    rng = np.random.default_rng(3)
    a, b = rng.standard_normal((2,) + g.shape).astype(dtype)
    ft = BoxTransforms(g)
    eps = np.finfo(dtype).eps
    fh = ft.rfft2(a, b)
    assert fh.shape == (2,) + g.fshape
    assert np.abs(fh - g.rfft2(np.stack([a, b]))).max() <= 50 * eps * np.abs(fh).max()
    back = ft.irfft2(fh)
    assert np.abs(back - np.stack([a, b])).max() <= 50 * eps * np.abs(a).max()
    again = ft.irfft2(ft.rfft2(b, a))
    assert again is back and np.abs(again[0] - b).max() <= 50 * eps * np.abs(b).max()
    one = ft.rfft2(a)          # one field: its 2-d spectrum, as Grid.rfft2 gives it
    assert one.shape == g.fshape and np.abs(one - g.rfft2(a)).max() <= 50 * eps * np.abs(one).max()
