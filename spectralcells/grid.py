"""The periodic grid: coordinates, wavenumbers, batched pyFFTW plans, spectral operators.

Arrays are ``(..., ny, nx)`` in real space and ``(..., ny, nx//2 + 1)`` in Fourier space
(``rfft2`` over the last two axes). Transforms are unnormalised forward and
``1/(nx ny)`` backward, so ``irfft2(rfft2(f)) == f``.

First derivatives use wavenumbers with the Nyquist mode set to zero: a real field's
Nyquist mode has no well-defined odd derivative, and zeroing it keeps
``int f_x g_y`` computed in Fourier space (Parseval) equal to the same integral
computed from real-space derivatives. The Laplacian keeps the full ``-k^2``.
"""
from __future__ import annotations

import os
import pickle
import threading
from pathlib import Path

import numpy as np

try:
    import pyfftw
except ImportError:  # pragma: no cover - pyFFTW is a hard dependency; this is for a clear error
    pyfftw = None

_FLAGS = {"estimate": "FFTW_ESTIMATE", "measure": "FFTW_MEASURE"}
_wisdom_lock = threading.Lock()
_wisdom_loaded = False


def wisdom_path() -> Path:
    base = os.environ.get("SPECTRALCELLS_CACHE") or os.environ.get("XDG_CACHE_HOME") \
        or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "spectralcells" / "fftw-wisdom.pickle"


def load_wisdom() -> None:
    """Import FFTW wisdom once per process; a stale or corrupt file is ignored."""
    global _wisdom_loaded
    with _wisdom_lock:
        if _wisdom_loaded:
            return
        _wisdom_loaded = True
        try:
            with open(wisdom_path(), "rb") as fh:
                pyfftw.import_wisdom(pickle.load(fh))
        except Exception:
            pass


def save_wisdom() -> None:
    path = wisdom_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        with open(tmp, "wb") as fh:
            pickle.dump(pyfftw.export_wisdom(), fh)
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only home only costs planning time


class Grid:
    """Geometry and spectral operators of an ``Lx x Ly`` periodic box with spacing ``h``.

    Parameters are physical lengths, so refining ``h`` at fixed ``size`` keeps the
    physics fixed.
    """

    def __init__(self, size, spacing, threads: int = 1, planner: str = "measure",
                 wisdom: bool = True, dtype=np.float64):
        self.Lx, self.Ly = float(size[0]), float(size[1])
        self.h = float(spacing)
        self.nx = round(self.Lx / self.h)
        self.ny = round(self.Ly / self.h)
        self.shape = (self.ny, self.nx)
        self.dtype = np.dtype(dtype)
        self.cdtype = np.result_type(self.dtype, np.complex64)
        self.threads = int(threads)
        self.planner = planner
        self.flags = (_FLAGS[planner], "FFTW_DESTROY_INPUT")
        self.use_wisdom = wisdom
        self.dA = self.h * self.h
        self.x = np.arange(self.nx) * self.h
        self.y = np.arange(self.ny) * self.h
        kx = 2 * np.pi * np.fft.rfftfreq(self.nx, d=self.h)
        ky = 2 * np.pi * np.fft.fftfreq(self.ny, d=self.h)
        self.kx_full, self.ky_full = kx, ky
        kx1, ky1 = kx.copy(), ky.copy()
        if self.nx % 2 == 0:
            kx1[-1] = 0.0
        if self.ny % 2 == 0:
            ky1[self.ny // 2] = 0.0
        dt = self.dtype
        self.kx = kx1[None, :].astype(dt)            # (1, nkx), first-derivative wavenumbers
        self.ky = ky1[:, None].astype(dt)            # (ny, 1)
        self.k2 = (kx[None, :] ** 2 + ky[:, None] ** 2).astype(dt)  # (ny, nkx), Laplacian
        self.ikx = (1j * self.kx).astype(self.cdtype)
        self.iky = (1j * self.ky).astype(self.cdtype)
        # Parseval weights of the half spectrum: columns 1..nx/2-1 stand for two modes.
        w = np.full(kx.shape, 2.0)
        w[0] = 1.0
        if self.nx % 2 == 0:
            w[-1] = 1.0
        self.parseval_w = (w[None, :] * self.dA / (self.nx * self.ny)).astype(dt)
        self._plans: dict = {}
        self._backends: dict = {}

    def backend(self, name: str = "numpy"):
        """The array operations of the time step on this grid's arrays
        (:mod:`spectralcells.backend`): ``"numpy"`` (the reference) or ``"numba"``
        (fused kernels); one object per name, built on first use."""
        if name not in self._backends:
            from .backend import BACKENDS

            self._backends[name] = BACKENDS[name](self)
        return self._backends[name]

    @property
    def fshape(self) -> tuple[int, int]:
        return (self.ny, self.nx // 2 + 1)

    # -- plans ----------------------------------------------------------------------
    def plans(self, batch: int):
        """``(forward, inverse)`` FFTW objects for ``batch`` fields, built once.

        ``forward`` maps real ``(batch, ny, nx)`` to complex ``(batch, ny, nkx)``,
        ``inverse`` back (unnormalised). :meth:`rfft2` and :meth:`irfft2` run them on
        fresh arrays (``update_arrays``), so a plan keeps no big buffers alive and its
        ``input_array``/``output_array`` are those of its last call, possibly an array
        returned to a caller: point a plan at arrays of your own before executing it.
        """
        return self.plan(batch, inverse=False), self.plan(batch, inverse=True)

    def plan(self, batch: int, inverse: bool):
        """One of :meth:`plans`, built on first use only (a direction never used, such
        as the inverse of all cells when the solver runs its own plans, costs no
        memory)."""
        key = (int(batch), bool(inverse))
        if key not in self._plans:
            self._plans[key] = self.new_plan(batch, inverse=inverse)
        return self._plans[key]

    def new_plan(self, batch: int, inverse: bool, real=None, threads: int | None = None):
        """A private FFTW object for ``batch`` fields that owns its (aligned) arrays.

        The solver's hot loop writes straight into ``input_array`` and reads
        ``output_array`` (no copies, no normalisation pass: an inverse is
        unnormalised), which must not be the shared arrays behind :meth:`rfft2`.
        ``real``: an aligned ``(batch, ny, nx)`` array to use as the real end (two
        plans may share a buffer whose contents are dead in between). Planned with
        the grid's flags and threads (``threads``: another count); wisdom makes
        repeated plans cheap."""
        if pyfftw is None:
            raise RuntimeError("pyFFTW is not installed: pip install pyfftw")
        if self.use_wisdom:
            load_wisdom()
        if real is None:
            real = pyfftw.empty_aligned((int(batch),) + self.shape, dtype=self.dtype)
        cplx = pyfftw.empty_aligned((int(batch),) + self.fshape, dtype=self.cdtype)
        threads = self.threads if threads is None else int(threads)
        if inverse:
            plan = pyfftw.FFTW(cplx, real, axes=(-2, -1), direction="FFTW_BACKWARD",
                               flags=self.flags, threads=threads)
        else:
            plan = pyfftw.FFTW(real, cplx, axes=(-2, -1), direction="FFTW_FORWARD",
                               flags=self.flags, threads=threads)
        if self.use_wisdom and self.flags[0] != "FFTW_ESTIMATE":
            save_wisdom()
        return plan

    def _aligned_out(self, out, shape, dtype):
        if out is not None and out.dtype == dtype and out.shape == shape \
                and out.flags.c_contiguous and pyfftw.is_byte_aligned(out):
            return out, True
        return pyfftw.empty_aligned(shape, dtype=dtype), False

    def rfft2(self, f: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Forward transform of ``(batch, ny, nx)`` (or ``(ny, nx)``) real fields."""
        if f.ndim == 2:
            return self.rfft2(f[None])[0]
        fwd = self.plan(f.shape[0], inverse=False)
        src = pyfftw.empty_aligned(f.shape, dtype=self.dtype)   # FFTW may destroy it
        np.copyto(src, f)
        res, direct = self._aligned_out(out, (f.shape[0],) + self.fshape, self.cdtype)
        fwd.update_arrays(src, res)
        fwd.execute()
        if out is None or direct:
            return res
        np.copyto(out, res)
        return out

    def irfft2(self, fh: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Inverse transform; the input is left untouched (FFTW's c2r destroys its
        input, which is a private copy here)."""
        if fh.ndim == 2:
            return self.irfft2(fh[None])[0]
        inv = self.plan(fh.shape[0], inverse=True)
        src = pyfftw.empty_aligned(fh.shape, dtype=self.cdtype)
        np.copyto(src, fh)
        res, direct = self._aligned_out(out, (fh.shape[0],) + self.shape, self.dtype)
        inv.update_arrays(src, res)
        inv.execute()
        res *= 1.0 / (self.nx * self.ny)
        if out is None or direct:
            return res
        np.copyto(out, res)
        return out

    # -- spectral operators (Fourier in, Fourier out) --------------------------------
    def drop_nyquist(self, fh):
        """Zero the Nyquist row/column of half spectra in place (even grids).

        The solver keeps them at zero: their odd derivatives and fractional shifts are
        undefined for real fields, and treating x (stored once by rfft) and y (stored
        as a pair) alike keeps a square grid's rotation symmetry exact."""
        if self.ny % 2 == 0:
            fh[..., self.ny // 2, :] = 0.0
        if self.nx % 2 == 0:
            fh[..., -1] = 0.0
        return fh

    def grad_hat(self, fh):
        return self.ikx * fh, self.iky * fh

    def lap_hat(self, fh):
        return -self.k2 * fh

    def div_hat(self, ax_h, ay_h):
        return self.ikx * ax_h + self.iky * ay_h

    # -- convenience real-space operators (tests, analysis) --------------------------
    def grad(self, f):
        fh = self.rfft2(f)
        return self.irfft2(self.ikx * fh), self.irfft2(self.iky * fh)

    def laplacian(self, f):
        return self.irfft2(-self.k2 * self.rfft2(f))

    def integrate(self, f, axes=(-2, -1)):
        return f.sum(axis=axes) * self.dA

    def parseval(self, ah, bh):
        """``int a b dx`` from the half spectra of two real fields (summed over the
        last two axes)."""
        return np.sum(self.parseval_w * (ah.real * bh.real + ah.imag * bh.imag), axis=(-2, -1))

    def shift_factors(self, dx, dy):
        """Fourier multipliers ``exp(-i k . d)`` that translate field ``i`` by
        ``(dx[i], dy[i])``; built from the two separable factors, shape ``(n, ny, nkx)``."""
        ex, ey = self.shift_axes(dx, dy)
        return ey[:, :, None] * ex[:, None, :]

    def shift_axes(self, dx, dy):
        """The separable factors of :meth:`shift_factors`: ``exp(-i kx dx_i)``
        ``(n, nkx)`` and ``exp(-i ky dy_i)`` ``(n, ny)`` (fused kernels multiply them on
        the fly instead of storing the ``(n, ny, nkx)`` product)."""
        ex = np.exp(-1j * np.outer(dx, self.kx[0])).astype(self.cdtype)
        ey = np.exp(-1j * np.outer(dy, self.ky[:, 0])).astype(self.cdtype)
        return ex, ey

    def meshgrid(self):
        return np.meshgrid(self.x, self.y)  # X, Y of shape (ny, nx)


class BoxTransforms:
    """Forward and inverse transforms of a few fields of one grid at a time, each batch
    size planned once (:meth:`Grid.new_plan`) and owning its arrays: a layer's box
    fields at every step (``P``, the active stress, ``G``) without the lookup, aligned
    copy and allocation of :meth:`Grid.rfft2` and :meth:`Grid.irfft2` per call. The
    results are the plans' own arrays, overwritten by the next call of the same batch
    size: read them before."""

    def __init__(self, grid: Grid):
        self.grid = grid
        self._plans: dict = {}
        self._scale = grid.dtype.type(1.0 / (grid.nx * grid.ny))

    # below this many points a batch runs on one thread: FFTW's threads cost more than
    # they save on a few box fields of the paper's 108 x 108 (validation/step_profile.py:
    # 0.21 ms a step on one thread, 0.35 on two)
    THREADED_POINTS = 2 ** 17

    def _plan(self, batch: int, inverse: bool):
        key = (batch, inverse)
        if key not in self._plans:
            g = self.grid
            threads = g.threads if batch * g.nx * g.ny >= self.THREADED_POINTS else 1
            self._plans[key] = g.new_plan(batch, inverse=inverse, threads=threads)
        return self._plans[key]

    def rfft2(self, *fields):
        """The spectra ``(len(fields), ny, nkx)`` of the real fields ``(ny, nx)``; of one
        field, its ``(ny, nkx)`` spectrum (as :meth:`Grid.rfft2` of a 2-d field)."""
        p = self._plan(len(fields), inverse=False)
        for j, f in enumerate(fields):
            p.input_array[j] = f
        p.execute()
        return p.output_array[0] if len(fields) == 1 else p.output_array

    def irfft2(self, spectra):
        """The real fields ``(batch, ny, nx)`` of the half spectra ``(batch, ny, nkx)``
        (the ``1/(nx ny)`` applied to the spectra on the way in)."""
        p = self._plan(spectra.shape[0], inverse=True)
        np.multiply(spectra, self._scale, out=p.input_array)
        p.execute()
        return p.output_array
