"""Per-cell windows: each cell's field on a small periodic grid that follows the cell.

A cell's phase field is 1 inside, 0 far outside, and approaches 0 exponentially, as
``exp(-2 d/lam)`` at a distance ``d`` beyond its interface. Stored on the whole box, a
cell spends almost all of its points on zeros, and a layer that grows with its box
costs ``cells x area``, i.e. quadratic in the number of cells. With
``numerics.window = W`` each cell lives instead on a ``W x W`` periodic window (same
spacing ``h``) centred on it: the step is still spectral and batched over all cells
(derivatives, Laplacians and the implicit solve on the window's own wavenumbers), but
costs ``cells x W^2``, linear in the number of cells at fixed packing.

The window ``i`` covers the grid points ``origin_i + (0..wy-1, 0..wx-1)`` (wrapped). What
couples cells is exchanged through the grid: the sums over cells (``sum phi^2``, the
pressure ``P``, the active stress) are scattered from the windows onto the grid, their
gradients taken there by one transform of a single scalar field, and read back at the
window points (:func:`spectralcells.kernels.cell_sums`,
:func:`spectralcells.kernels.local_rate`, the kernels of the whole box with the
windows' origins). Adhesion is explicit here: the
implicit rank-one solve needs all cells on one set of wavenumbers.

After each step a cell whose centre has drifted more than a grid spacing from its
window's centre is re-centred: its spectrum is multiplied by ``exp(i k . s h)`` for the
integer shift ``s`` (an exact roll) and ``origin_i += s``. The roll carries the few
values at one edge of the window to the other; the window must be large enough that
the field there is negligible (the ``window`` guard of :mod:`spectralcells.guards`).

What windows drop: with adhesion, a whole-box field ``phi_i`` carries a faint imprint
of every other cell's interfaces, anywhere in the box, since ``-2 omega lam sum_j lap
phi_j`` acts on ``phi_i`` where it is zero. Windows keep it only within ``W/2`` of the
cell, as the published code's per-cell patches do; how far that moves ``phi`` against
the whole box is measured by ``validation/throughput.py --windows``, time averages of a
long run by ``validation/windows.py`` (docs/numerics.md, docs/performance.md).

With ``W`` equal to the box the windows are the whole box, shifted: the results equal
those of the whole-box solver with explicit adhesion to round-off
(``tests/test_windows.py``).
"""
from __future__ import annotations

import numpy as np

from . import kernels as _kernels, physics, terms as _terms
from .geometry import AdhesionSplit, window_index, windows_on_box
from .grid import Grid
from .model import CellLayer

RECENTRE = 1.0   # re-centre a window when its cell is more than this many points off
OVERLAP_MARGIN = 2.0   # largest windows over a point, in units of their mean (stabiliser)
WINDOW_EDGE_WIDTH = 2  # grid points: the edge of a window (the ``window`` guard)


def spatial_order(origin, block: int = 16):
    """A permutation of the cells that visits them along a Z-order (Morton) curve of
    their windows' origins in ``block``-point tiles: cells near each other in space
    come one after the other, so the passes that scatter onto and gather from the grid
    find its lines in cache. Depends on the origins alone, so a resumed run visits the
    cells in the same order."""
    y = (origin[:, 0] // block).astype(np.int64)
    x = (origin[:, 1] // block).astype(np.int64)
    code = np.zeros(len(origin), np.int64)
    for b in range(int(max(y.max(initial=0), x.max(initial=0))).bit_length()):
        code |= ((x >> b) & 1) << (2 * b) | ((y >> b) & 1) << (2 * b + 1)
    return np.argsort(code, kind="stable")


def window_edge_fraction(phi, total=None, width=WINDOW_EDGE_WIDTH):
    """Fraction of each cell's ``int phi^2`` within ``width`` points of the edge of its
    window (``phi``: window fields), ``(cell,)``. ``total``: ``sum phi^2`` per cell."""
    if total is None:
        total = np.einsum("ijk,ijk->i", phi, phi)
    core = phi[:, width:-width, width:-width]
    return (total - np.einsum("ijk,ijk->i", core, core)) / np.maximum(total, 1e-300)


def window_grid(grid: Grid, window: float) -> Grid:
    """The grid of a ``window x window`` periodic patch with ``grid``'s spacing, planner
    and dtype (``window`` a length, rounded to whole points, at most the box)."""
    n = int(round(window / grid.h))
    if n > min(grid.nx, grid.ny):
        raise ValueError(f"numerics.window = {window:g} is larger than the box "
                         f"{grid.Lx:g}x{grid.Ly:g}")
    return Grid((n * grid.h, n * grid.h), grid.h, threads=grid.threads, planner=grid.planner,
                wisdom=grid.use_wisdom, dtype=grid.dtype)


class Windows:
    """Maps between the windows ``(cell, wy, wx)`` of :attr:`cell_grid` and the box
    ``grid``; ``origin`` arrays are ``(cell, 2)`` integers ``(y, x)`` in grid points.
    The geometry of a :class:`WindowLayer` (the methods of
    :class:`spectralcells.geometry.BoxGeometry`)."""

    one_frame = False   # each cell on its own window's wavenumbers

    def __init__(self, grid: Grid, cell_grid: Grid, stabiliser: float | None = None):
        self.grid = grid
        self.cell_grid = cell_grid
        self.shape = cell_grid.shape
        self.stabiliser = stabiliser
        self._wk2 = None        # parseval_w k^2 of the windows, interleaved (free_energy)
        self._frames = None     # (origin, frames(origin)) of the last call

    def adhesion(self, model, n, option="implicit") -> AdhesionSplit:
        """Adhesion stays explicit on windows (the rank-one implicit solve needs every
        cell on one set of wavenumbers; ``option`` is not read), with the stabiliser
        ``s`` of :func:`adhesion_stabiliser` or the constructor's ``stabiliser`` (0
        switches it off)."""
        s = self.stabiliser
        if s is None:
            s = adhesion_stabiliser(model, n, self.cell_grid, self.grid) \
                if n > 1 and model.omega != 0.0 else 0.0
        return AdhesionSplit(("ch-gradient",), (), float(s))

    # ---- the geometry of the explicit pass ----------------------------------------------
    def frames(self, origin):
        """``(oy, ox, order)``: the windows' origins and the order the passes visit the
        cells in (:func:`spatial_order`). Kept for the origins of the last call: they
        change only when a cell is re-centred, and working them out took 0.1 ms a step,
        more than the cheapest kernel."""
        last = self._frames
        if last is not None and last[0].shape == origin.shape \
                and np.array_equal(last[0], origin):
            return last[1]
        out = (np.ascontiguousarray(origin[:, 0]), np.ascontiguousarray(origin[:, 1]),
               spatial_order(origin))
        self._frames = (np.array(origin, copy=True), out)
        return out

    def to_box(self, f, origin, dtype=None, cells=slice(None)):
        """:meth:`to_grid` of the cells ``cells`` of ``f`` (``origin``: of all the cells
        of ``f``)."""
        return self.to_grid(f[cells], origin[cells], dtype)

    def place(self, phi):
        """``(fields, origin)``: whole-box fields ``phi`` cut into windows centred on
        their cells."""
        g = self.grid
        phi = np.asarray(phi, dtype=g.dtype)
        cx, cy = physics.centre_of_mass(g.rfft2(phi), g)
        origin = self.origins_for(cx, cy)
        return self.cut(phi, origin), origin

    def from_relaxation(self, phih, origin):
        """``(phih, origin)`` a run starts from after the passive relaxation ended at
        ``phih``: the relaxed windows as they are (no field goes onto the box)."""
        return phih, origin

    def embed(self, phi, origin):
        """``(fields, origin)``: window fields ``phi`` ``(cell, wy, wx)`` at ``origin``
        on this geometry's windows, at least as large, centred on the same points. The
        values are copied as they are and the points around them are zero: exact where
        a field was zero at its window's edge, as the ``window`` guard holds it (at most
        1 % of ``int phi^2`` within two points of the edge) up to the state it stopped
        a run at, so that a run outgrowing its windows goes on from its last checkpoint
        on larger ones (:func:`spectralcells.checkpoint.grow_windows`)."""
        n, wy, wx = phi.shape
        WY, WX = self.shape
        if wy > WY or wx > WX:
            raise ValueError(f"windows of {wy}x{wx} points do not fit in {WY}x{WX}")
        dy, dx = (WY - wy) // 2, (WX - wx) // 2
        out = np.zeros((n, WY, WX), self.cell_grid.dtype)
        out[:, dy:dy + wy, dx:dx + wx] = phi
        g = self.grid
        origin = np.asarray(origin)
        moved = np.stack([(origin[:, 0] - dy) % g.ny, (origin[:, 1] - dx) % g.nx], axis=1)
        return out, moved.astype(origin.dtype)

    def check_origin(self, origin, n):
        """Raises :class:`ValueError` when ``origin`` cannot be the windows' origins of
        ``n`` cells: ``(n, 2)`` integers."""
        if origin is None:
            raise ValueError("origin (the windows' positions) is missing")
        origin = np.asarray(origin)
        if origin.shape != (n, 2):
            raise ValueError(f"origin has shape {origin.shape}, the scene needs {(n, 2)}")
        if origin.dtype.kind != "i":
            raise ValueError(f"origin has dtype {origin.dtype}, expected integer")

    def edge_fraction(self, phi, total=None):
        """:func:`window_edge_fraction` of window fields ``phi``."""
        return window_edge_fraction(phi, total)

    # ---- index maps ---------------------------------------------------------------------
    def _index(self, origin):
        return window_index(origin, self.shape, self.grid.shape)

    def origins_for(self, cx, cy):
        """Origins of windows centred on the points ``(cx, cy)`` (lengths)."""
        g = self.grid
        wy, wx = self.shape
        oy = (np.rint(np.asarray(cy) / g.h).astype(np.int64) - wy // 2) % g.ny
        ox = (np.rint(np.asarray(cx) / g.h).astype(np.int64) - wx // 2) % g.nx
        return np.stack([oy, ox], axis=1)

    def cut(self, phi, origin):
        """The windows of whole-box fields ``(cell, NY, NX)``."""
        rows, cols = self._index(origin)
        return np.ascontiguousarray(phi[np.arange(len(origin))[:, None, None], rows, cols])

    def gather(self, field, origin):
        """A grid field ``(NY, NX)`` read at every window's points, ``(cell, wy, wx)``."""
        rows, cols = self._index(origin)
        return field[rows, cols]

    def scatter(self, f, origin):
        """``sum_i f_i`` of window fields, on the grid ``(NY, NX)``."""
        rows, cols = self._index(origin)
        out = np.zeros(self.grid.shape, np.result_type(f.dtype, np.float64))
        np.add.at(out, (np.broadcast_to(rows, f.shape), np.broadcast_to(cols, f.shape)), f)
        return out

    def to_grid(self, f, origin, dtype=None):
        """Window fields placed on the whole box, ``(cell, NY, NX)`` (output, analysis;
        the one place where memory grows with cells x box)."""
        return windows_on_box(f, origin, self.grid.shape, dtype)

    def discs(self, centres, radii, lam, profile="tanh"):
        """``(phi, origin)``: :func:`spectralcells.initial.disc_fields` drawn on windows
        centred on the discs."""
        from .initial import disc_fields

        g, cg = self.grid, self.cell_grid
        centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        origin = self.origins_for(centres[:, 0], centres[:, 1])
        local = np.stack([(centres[:, 0] - origin[:, 1] * g.h) % g.Lx,
                          (centres[:, 1] - origin[:, 0] * g.h) % g.Ly], axis=1)
        return disc_fields(cg, local, radii, lam, profile, cg.dtype), origin

    # ---- kinematics ---------------------------------------------------------------------
    def offsets(self, phih):
        """Each cell's centre of mass relative to its window's centre, in points
        ``(y, x)`` (the window's circular mean)."""
        cg = self.cell_grid
        wy, wx = self.shape
        cx, cy = physics.centre_of_mass(phih, cg)
        dx = physics.minimum_image(cx / cg.h - wx // 2, wx)
        dy = physics.minimum_image(cy / cg.h - wy // 2, wy)
        return dy, dx

    def centres(self, phih, origin):
        """Centres of mass ``(x, y)`` on the box, in ``[0, L)``."""
        g = self.grid
        wy, wx = self.shape
        dy, dx = self.offsets(phih)
        cx = ((origin[:, 1] + wx // 2 + dx) * g.h) % g.Lx
        cy = ((origin[:, 0] + wy // 2 + dy) * g.h) % g.Ly
        return cx, cy

    def recentre(self, phih, origin, levels=()):
        """Re-centres the windows whose cells drifted more than :data:`RECENTRE` points:
        an exact roll of ``phih`` (and of the stored levels' spectra) by whole points,
        ``origin`` updated; all in place. Returns the number of cells moved."""
        dy, dx = self.offsets(phih)
        sy = np.where(np.abs(dy) > RECENTRE, np.rint(dy), 0).astype(np.int64)
        sx = np.where(np.abs(dx) > RECENTRE, np.rint(dx), 0).astype(np.int64)
        moved = np.nonzero((sx != 0) | (sy != 0))[0]
        if moved.size == 0:
            return 0
        h = self.cell_grid.h
        E = self.cell_grid.shift_factors(-sx[moved] * h, -sy[moved] * h)
        for arr in [phih] + [a for lev in levels for a in (lev.uh, lev.Nh)]:
            arr[moved] *= E
        g = self.grid
        origin[moved, 0] = (origin[moved, 0] + sy[moved]) % g.ny
        origin[moved, 1] = (origin[moved, 1] + sx[moved]) % g.nx
        return int(moved.size)

    # ---- diagnostics --------------------------------------------------------------------
    def free_energy(self, phi, phih, area, origin, terms):
        """:func:`spectralcells.physics.free_energy` of window fields at ``origin``
        (``terms``: the layer's :class:`spectralcells.terms.Terms`): the one-cell
        integrals on each window, the pair integrals through sums on the grid."""
        cg = self.cell_grid
        if self._wk2 is None and _kernels.AVAILABLE:
            self._wk2 = physics.parseval_k2_table(cg)
        well, grad2 = physics.one_cell_integrals(phi, phih, cg, self._wk2)
        pairs = gS = 0.0
        if phi.shape[0] > 1:
            Q, Q4, S = self._sums(phi, origin)
            pairs = float(np.sum(Q * Q - Q4)) * cg.dA
            g = self.grid
            Sh = g.drop_nyquist(g.rfft2(S))
            gS = float(np.sum(g.parseval_w * g.k2 * (Sh.real ** 2 + Sh.imag ** 2)))
        return terms.free_energy(_terms.Integrals(well=well, grad2=grad2, area=area,
                                                  pairs=pairs, grad_sum=gS))

    def _sums(self, phi, origin):
        """``sum phi^2``, ``sum phi^4``, ``sum phi`` on the grid (the fused scatter when
        numba is there)."""
        if not _kernels.AVAILABLE:
            return (self.scatter(phi * phi, origin), self.scatter(phi ** 4, origin),
                    self.scatter(phi, origin))
        d = np.zeros(phi.shape[0])
        Q, Q4, S = _kernels.cell_sums(phi, phi, *self.frames(origin), d, d, True, False,
                                      True, *self.grid.shape)[:3]
        return Q, Q4, S


def adhesion_stabiliser(model, n, cell_grid, grid) -> float:
    """The diffusivity ``s`` moved from the explicit to the implicit side (``2 lam s
    lap phi_i`` implicit, the same explicitly) so that explicit adhesion is stable at any
    ``dt``.

    Where ``M`` windows overlap, the explicit adhesion ``2 omega lam sum_{j!=i} lap
    phi_j`` acts on the mode common to the ``M`` cells (their tails, far from any
    interface) as a diffusion of ``2 lam omega (M - 1)``: forward Euler for it is
    unstable once ``dt`` times it times ``k_max^2`` exceeds about 2 plus the implicit
    part's share (for all cells on the whole box, ``M`` is the cell count, which is why
    the box solver treats adhesion implicitly). Per mode, backward/forward Euler is
    stable for every ``dt`` when ``omega (M - 1) <= gamma + 2 s`` (the other modes need
    only ``omega < gamma``, which the scene checks), so
    ``s = (omega (M_max - 1) - gamma)/2``, with ``M_max`` :data:`OVERLAP_MARGIN` times
    the mean number of windows over a point (at most the cells), from the scene alone so
    that a resumed run is bit-identical: relaxed layers stay below twice the mean, and
    SBDF2 at ``dt = 1`` on the paper's monolayer needs more than the mean itself
    (``validation/throughput.py``; docs/numerics.md, per-cell windows). The stabiliser costs SBDF1 accuracy, the more
    the larger ``W`` (docs/performance.md)."""
    mean = n * cell_grid.Lx * cell_grid.Ly / (grid.Lx * grid.Ly)
    m_max = min(n, int(np.ceil(OVERLAP_MARGIN * mean)) + 1)
    return max(0.0, 0.5 * (model.omega * (m_max - 1) - model.gamma))


class WindowLayer(CellLayer):
    """:class:`spectralcells.model.CellLayer` with every cell on its own window (module
    docstring): its geometry is :class:`Windows`, ``grid`` the box, ``cell_grid`` the
    windows' grid; the windows' origins come with each evaluation
    (:meth:`CellLayer.explicit`). Adhesion explicit, with the stabiliser ``s`` of
    :func:`adhesion_stabiliser` (``stabiliser``: another ``s``, 0 to switch it off;
    :meth:`Windows.adhesion`)."""

    def __init__(self, model, grid, cell_grid, n_cells, R, advect="none", kernels=None,
                 coupling="implicit", dt=None, reuse_rate=False, stabiliser=None,
                 extra_terms=()):
        self.windows = Windows(grid, cell_grid, stabiliser)
        super().__init__(model, cell_grid, n_cells, R, advect=advect, kernels=kernels,
                         coupling=coupling, dt=dt, geometry=self.windows,
                         reuse_rate=reuse_rate, extra_terms=extra_terms)
