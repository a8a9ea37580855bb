"""Where each cell's field lives: the whole box, or windows that follow the cells.

A geometry answers one question for the layer's explicit pass: on which box points does
cell ``i``'s field live, and how do the sums over cells travel between the cells' frames
and the box. Cell ``i``'s field point ``(j, k)`` is the box point ``(oy_i + j, ox_i +
k)``, wrapped; the whole box (:class:`BoxGeometry`) is the geometry whose windows are
the box at origin 0, so the fused kernels and the NumPy reference are written once for
both. Per-cell windows are :class:`spectralcells.windows.Windows`, with the same
methods.

What only one geometry can do is a method or a property of it: the box has every cell
in one frame, on one set of wavenumbers (:attr:`BoxGeometry.one_frame`), so its active
stress comes from the spectra and adhesion can be implicit, the rank-one solve
(:meth:`BoxGeometry.adhesion`); windows sum the stress on the box and keep adhesion
explicit with a stabiliser (:meth:`spectralcells.windows.Windows.adhesion`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import initial, physics


class AdhesionSplit(NamedTuple):
    """How a geometry treats the adhesion term (:class:`spectralcells.terms.Terms`'
    arguments): ``implicit``, the names of the terms taken implicitly; ``fourier``, of the
    explicit ones, those evaluated in Fourier space; ``stabiliser``, the diffusivity
    ``s`` moved from the explicit to the implicit side."""

    implicit: tuple[str, ...]
    fourier: tuple[str, ...]
    stabiliser: float


def window_index(origin, window, box):
    """``(rows, cols)``, broadcastable to ``(cell, wy, wx)``: the box points ``(NY, NX) =
    box`` of windows of ``window = (wy, wx)`` points at ``origin`` ``(cell, 2)``
    (wrapped)."""
    rows = (origin[:, 0, None] + np.arange(window[0])) % box[0]
    cols = (origin[:, 1, None] + np.arange(window[1])) % box[1]
    return rows[:, :, None], cols[:, None, :]


def windows_on_box(f, origin, box, dtype=None):
    """Window fields ``f`` ``(cell, wy, wx)`` at ``origin`` on the box of ``box = (NY,
    NX)`` points, zero around each window: ``(cell, NY, NX)``."""
    out = np.zeros((f.shape[0],) + tuple(box), dtype or f.dtype)
    rows, cols = window_index(origin, f.shape[1:], box)
    out[np.arange(f.shape[0])[:, None, None], rows, cols] = f
    return out


class BoxGeometry:
    """Every cell on the whole box ``grid``: origins 0, cells visited in index order."""

    # every cell in one frame, on the box's wavenumbers: sums over cells can be taken on
    # the spectra (the active stress, the rank-one adhesion solve)
    one_frame = True

    def __init__(self, grid, n_cells: int):
        self.grid = grid          # the box
        self.cell_grid = grid     # where each cell's field lives
        z = np.zeros(int(n_cells), np.int64)
        self._frames = (z, z, np.arange(int(n_cells), dtype=np.int64))

    def adhesion(self, model, n, option="implicit") -> AdhesionSplit:
        """The box's adhesion (``option``: ``numerics.adhesion``): with every cell on one
        set of wavenumbers, ``-2 omega lam sum_{j!=i} lap phi_j`` is rank one across the
        cells, so ``"implicit"`` takes it into the solve (Sherman-Morrison, two divisions
        per wavenumber: stable at any step); ``"explicit"`` evaluates it in Fourier space.
        No stabiliser."""
        if option == "implicit":
            return AdhesionSplit(("ch-gradient", "adhesion"), (), 0.0)
        return AdhesionSplit(("ch-gradient",), ("adhesion",), 0.0)

    def frames(self, origin=None):
        """``(oy, ox, order)``: where each cell's field starts on the box and the order
        the passes visit the cells in."""
        return self._frames

    def scatter(self, f, origin=None):
        """``sum_i f_i`` on the box, ``(NY, NX)``."""
        return f.sum(axis=0)

    def gather(self, field, origin=None):
        """A box field read at every cell's points (a broadcast view here)."""
        return field[None]

    def to_box(self, f, origin=None, dtype=None, cells=slice(None)):
        """The fields ``f[cells]`` on the whole box ``(cell, NY, NX)``: a view of ``f``
        here (``dtype``: that of a new array, when one is made; ``origin``: of all the
        cells of ``f``)."""
        return f[cells]

    def place(self, phi):
        """``(fields, origin)``: whole-box fields ``phi`` on this geometry (here as they
        are, no origin)."""
        return phi, None

    def discs(self, centres, radii, lam, profile="tanh"):
        """``(phi, origin)``: :func:`spectralcells.initial.disc_fields` on the box (no
        origin)."""
        g = self.grid
        return initial.disc_fields(g, centres, radii, lam, profile, g.dtype), None

    def from_relaxation(self, phih, origin=None):
        """``(phih, origin)`` a run starts from after the passive relaxation ended at
        ``phih``: on the box the relaxed fields pass through real space once (the
        relaxation hands whole-box fields to the run, as :func:`spectralcells.simulation.
        relax` does, so that a run's trajectory does not depend on which route set it
        up)."""
        g = self.grid
        return g.drop_nyquist(g.rfft2(g.irfft2(phih))), None

    def embed(self, phi, origin):
        """``(fields, None)``: window fields ``phi`` ``(cell, wy, wx)`` at ``origin`` on the
        whole box, zero around each window (a run that outgrew its windows going on on
        the box: :meth:`spectralcells.windows.Windows.embed`)."""
        return windows_on_box(phi, np.asarray(origin), self.grid.shape, self.grid.dtype), None

    def check_origin(self, origin, n):
        """Raises :class:`ValueError` when ``origin`` cannot be this geometry's origins of
        ``n`` cells; every origin is 0 on the box, whatever a state holds."""

    def edge_fraction(self, phi, total=None):
        """Fraction of each cell's ``int phi^2`` near the edge of its frame, ``(cell,)``:
        0, the box has no edge (its fields are periodic)."""
        return np.zeros(phi.shape[0])

    def centres(self, phih, origin=None):
        """Centres of mass ``(x, y)`` on the box (:func:`physics.centre_of_mass`)."""
        return physics.centre_of_mass(phih, self.grid)

    def recentre(self, phih, origin=None, levels=()):
        """Fields on the box never move: nothing to re-centre (returns 0 cells moved)."""
        return 0

    def free_energy(self, phi, phih, area, origin, terms):
        """``F`` of the fields (:func:`spectralcells.physics.free_energy_fused`)."""
        return physics.free_energy_fused(phi, phih, area, self.grid, terms)
