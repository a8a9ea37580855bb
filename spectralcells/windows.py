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
window points (:func:`spectralcells.kernels.window_sums`,
:func:`spectralcells.kernels.local_rate_windows`). Adhesion is explicit here: the
implicit rank-one solve needs all cells on one set of wavenumbers.

After each step a cell whose centre has drifted more than a grid spacing from its
window's centre is re-centred: its spectrum is multiplied by ``exp(i k . s h)`` for the
integer shift ``s`` (an exact roll) and ``origin_i += s``. The roll carries the few
values at one edge of the window to the other; the window must be large enough that
the field there is negligible (the ``window`` guard of :mod:`spectralcells.guards`).

What windows drop: with adhesion, a whole-box field ``phi_i`` carries a faint imprint
(``|phi_i|`` up to 6e-3) of every other cell's interfaces, anywhere in the box, since
``-2 omega lam sum_j lap phi_j`` acts on ``phi_i`` where it is zero. Windows keep it
only within ``W/2`` of the cell, as the published code's per-cell patches do. Against
the whole box this is a 1.5e-2 relative L2 difference in ``phi`` after 20 time units on
the paper's monolayer, for any ``W`` from 24 to 64 (2e-3 to 4e-3 without adhesion):
``validation/throughput.py --windows``; time averages of a long run are compared by
``validation/windows.py`` (docs/performance.md).

With ``W`` equal to the box the windows are the whole box, shifted: the results equal
those of the whole-box solver with explicit adhesion to round-off
(``tests/test_windows.py``).
"""
from __future__ import annotations

import numpy as np

from . import kernels as _kernels, physics
from .grid import Grid
from .model import CellLayer, Rates

RECENTRE = 1.0   # re-centre a window when its cell is more than this many points off
OVERLAP_MARGIN = 2.0   # largest windows over a point, in units of their mean (stabiliser)


def spatial_order(origin, block: int = 16):
    """A permutation of the cells that visits them along a Z-order (Morton) curve of
    their windows' origins in ``block``-point tiles: cells near each other in space
    come one after the other, so the passes that scatter onto and gather from the grid
    find its lines in cache (on 3728 cells: 14 % off the step). Depends on the origins
    alone, so a resumed run visits the cells in the same order."""
    y = (origin[:, 0] // block).astype(np.int64)
    x = (origin[:, 1] // block).astype(np.int64)
    code = np.zeros(len(origin), np.int64)
    for b in range(int(max(y.max(initial=0), x.max(initial=0))).bit_length()):
        code |= ((x >> b) & 1) << (2 * b) | ((y >> b) & 1) << (2 * b + 1)
    return np.argsort(code, kind="stable")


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
    ``grid``; ``origin`` arrays are ``(cell, 2)`` integers ``(y, x)`` in grid points."""

    def __init__(self, grid: Grid, cell_grid: Grid):
        self.grid = grid
        self.cell_grid = cell_grid
        self.shape = cell_grid.shape

    # ---- index maps ---------------------------------------------------------------------
    def _index(self, origin):
        g = self.grid
        rows = (origin[:, 0, None] + np.arange(self.shape[0])) % g.ny
        cols = (origin[:, 1, None] + np.arange(self.shape[1])) % g.nx
        return rows[:, :, None], cols[:, None, :]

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

    def sum_to_grid(self, f, origin):
        """``sum_i f_i`` of window fields, on the grid ``(NY, NX)``."""
        rows, cols = self._index(origin)
        out = np.zeros(self.grid.shape, np.result_type(f.dtype, np.float64))
        np.add.at(out, (np.broadcast_to(rows, f.shape), np.broadcast_to(cols, f.shape)), f)
        return out

    def to_grid(self, f, origin, dtype=None):
        """Window fields placed on the whole box, ``(cell, NY, NX)`` (output, analysis;
        the one place where memory grows with cells x box)."""
        out = np.zeros((f.shape[0],) + self.grid.shape, dtype or f.dtype)
        rows, cols = self._index(origin)
        out[np.arange(f.shape[0])[:, None, None], rows, cols] = f
        return out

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
    def free_energy(self, phi, phih, area, origin, m, R):
        """:func:`spectralcells.physics.free_energy` of window fields at ``origin``
        (``m``: the model): the one-cell terms on each window, the pair terms through
        sums on the grid."""
        cg = self.cell_grid
        grad2 = np.sum(cg.parseval_w * cg.k2 * (phih.real ** 2 + phih.imag ** 2))
        well = 4.0 * np.sum((phi * (1 - phi)) ** 2) * cg.dA
        F = m.gamma / m.lam * (well + m.lam * m.lam * grad2)
        F += float(np.sum(m.mu * (1.0 - np.asarray(area) / (np.pi * R * R)) ** 2))
        if phi.shape[0] > 1:
            Q, Q4, S = self._sums(phi, origin)
            F += m.kappa / m.lam * 0.5 * np.sum(Q * Q - Q4) * cg.dA
            g = self.grid
            Sh = g.drop_nyquist(g.rfft2(S))
            gS = np.sum(g.parseval_w * g.k2 * (Sh.real ** 2 + Sh.imag ** 2))
            F += 2.0 * m.omega * m.lam * 0.5 * (gS - grad2)
        return float(F)

    def _sums(self, phi, origin):
        """``sum phi^2``, ``sum phi^4``, ``sum phi`` on the grid (the fused scatter when
        numba is there)."""
        if not _kernels.AVAILABLE:
            return (self.sum_to_grid(phi * phi, origin), self.sum_to_grid(phi ** 4, origin),
                    self.sum_to_grid(phi, origin))
        b = [np.zeros(self.grid.shape, phi.dtype) for _ in range(5)]
        d = np.zeros(phi.shape[0])
        _kernels.window_sums(phi, phi, np.ascontiguousarray(origin[:, 0]),
                             np.ascontiguousarray(origin[:, 1]), spatial_order(origin), d, d,
                             True, False, b[0], b[1], b[2], b[3], b[4], b[0], b[0])
        return b[0], b[1], b[2]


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
    that a resumed run is bit-identical. Relaxed layers reach 1.3-1.4 times the mean;
    SBDF2 at ``dt = 1`` on the paper's monolayer broke down with a margin of 1 and held
    with 1.5 and 2 (``validation/throughput.py`` runs), so 2. The stabiliser costs
    SBDF1 accuracy, the more the larger ``W`` (docs/performance.md)."""
    mean = n * cell_grid.Lx * cell_grid.Ly / (grid.Lx * grid.Ly)
    m_max = min(n, int(np.ceil(OVERLAP_MARGIN * mean)) + 1)
    return max(0.0, 0.5 * (model.omega * (m_max - 1) - model.gamma))


class WindowLayer(CellLayer):
    """:class:`spectralcells.model.CellLayer` with every cell on its own window (module
    docstring). ``grid`` is the box, ``cell_grid`` the windows' grid; the windows'
    origins come with each evaluation (:meth:`explicit`). Adhesion explicit."""

    def __init__(self, model, grid, cell_grid, n_cells, R, advect="none", kernels=None,
                 coupling="implicit", dt=None, reuse_rate=False):
        super().__init__(model, cell_grid, n_cells, R, adhesion="explicit", advect=advect,
                         kernels=kernels, coupling=coupling, dt=dt, box=grid,
                         reuse_rate=reuse_rate)
        self.stab = adhesion_stabiliser(model, self.n, cell_grid, grid) if \
            self.has_adhesion else 0.0
        # implicit 2 lam (gamma + s) k^2, explicit -2 lam s lap phi_i in the local rate
        self.lin_diag = 2.0 * model.lam * cell_grid.k2 * (model.gamma + self.stab)
        self.windows = Windows(grid, cell_grid)
        self.origin = np.zeros((self.n, 2), np.int64)
        self.windowed = True

    def explicit(self, phih, theta, v_prev=None, origin=None) -> Rates:
        """:meth:`CellLayer.explicit` of the window fields ``phih`` whose windows sit at
        ``origin`` ``(cell, 2)`` on the box (kept for the step that follows)."""
        if origin is None:
            raise ValueError("WindowLayer.explicit needs the windows' origin")
        self.origin = origin
        return super().explicit(phih, theta, v_prev)

    def _frames(self):
        oy = np.ascontiguousarray(self.origin[:, 0])
        ox = np.ascontiguousarray(self.origin[:, 1])
        return oy, ox, spatial_order(self.origin)

    def _explicit_fused(self, phih, theta, v_prev=None) -> Rates:
        """The fused pass of :class:`CellLayer` on windows: spectra, inverse transforms,
        one scatter of the window fields onto the grid (:func:`kernels.window_sums`),
        the scalar fields there, one pass over the windows for the local rate and the
        forces, the forward transform."""
        m, cg, n = self.m, self.grid, self.n
        b = self._buffers()
        gb = self._box_buffers()
        oy, ox, order = self._frames()
        fwd = b["fwd"]
        # the active stress is summed on the grid, not from the spectra (module doc)
        phi, lap, area, Dxx, Dxy, t = self._fields(phih, b, 0.0, False)
        if lap is None:
            lap = phi    # unread without adhesion

        adh, stress = self.has_adhesion, self.has_active_stress
        interacting = self.has_repulsion or adh
        P = None
        if interacting or stress:
            _kernels.window_sums(phi, lap, oy, ox, order, Dxx, Dxy, adh, stress, gb["Q"],
                                 gb["Q4"], gb["S"], gb["LS"], gb["T"], gb["SXX"], gb["SXY"])
            if interacting:
                Q = gb["Q"]
                kappa = m.kappa if self.has_repulsion else 0.0
                P = (2.0 * kappa / m.lam) * (Q * Q - gb["Q4"])
                if adh:
                    P -= 2.0 * m.omega * m.lam * (gb["S"] * gb["LS"] - gb["T"])
            t = self._tick("pressure", t)
        G = self._forces_field(P, gb["SXX"] if stress else None, gb["SXY"] if stress else None)
        coupled = G is not None
        if G is None:
            G = (gb["Q"], gb["Q"])    # unread
        t = self._tick("scalar", t)
        fx, fy = np.zeros(n), np.zeros(n)
        cover = self._cover_args(coupled)
        if "zeros_box" not in b:
            b["zeros_box"] = np.zeros(self.box.shape, cg.dtype)
        Q = gb["Q"] if self.has_repulsion else b["zeros_box"]   # kappa = 0: unread
        dropped = _kernels.local_rate_windows(
            phi, lap, oy, ox, order, area, Q, gb["LS"], G[0], G[1], coupled, adh,
            float(m.gamma), float(m.lam), float(m.mu),
            float(m.kappa) if self.has_repulsion else 0.0, float(m.omega) if adh else 0.0,
            self.stab, self.R, cg.dA, fwd.input_array, fx, fy, *cover)
        t = self._tick("local", t)
        Nh = self._forward(b, fwd)
        t = self._tick("forward", t)
        vx, vy = self._velocities(phi, fx, fy, theta, v_prev, cover, dropped)
        t = self._tick("coupling", t)
        self._fourier_terms(Nh, phih, vx, vy, b)
        self._tick("fourier", t)
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vx, vcy=vy, vx=vx, vy=vy)

    def _velocities(self, phi, fx, fy, theta, v_prev, cover, dropped):
        m = self.m
        if self.has_polar:
            px, py = physics.polar_unit(theta)
            fx += m.alpha * px
            fy += m.alpha * py
        if self.coupling is None:
            return fx / m.xi, fy / m.xi
        c = self.coupling
        if cover[0]:
            c.dropped = int(dropped)
            return c.velocities(phi, fx, fy, v_prev, covered=True, origin=self.origin)
        # no cover from the pass (numpy path): the coupling's own, on whole-box fields
        return c.velocities(self.windows.to_grid(phi, self.origin), fx, fy, v_prev)

    def _fourier_terms(self, Nh, phih, vx, vy, b):
        # adhesion is in the real-space rate; only advection is left
        if self.advect == "explicit" and vx is not None:
            _kernels.advect_explicit(Nh, phih, b["ikx"], b["iky"], vx, vy)

    def _explicit_numpy(self, phih, theta, v_prev=None) -> Rates:
        """The reference: the NumPy expressions of :mod:`spectralcells.physics` with
        gathers and scatters by fancy indexing."""
        m, cg, W, o = self.m, self.grid, self.windows, self.origin
        phi = cg.irfft2(phih)
        area = physics.areas(phi, cg.dA)
        Dxx, Dxy = physics.deformation_tensor(phih, cg)
        dF = physics.bulk_ch(phi, m.gamma, m.lam) + physics.area_term(phi, area, m.mu, self.R)
        lap = cg.irfft2(-cg.k2 * phih) if self.has_adhesion or self.velocity == "local" \
            else None
        P = None
        if self.has_repulsion or self.has_adhesion:
            Q = W.sum_to_grid(phi * phi, o)
            kappa = m.kappa if self.has_repulsion else 0.0
            P = (2.0 * kappa / m.lam) * (Q * Q - W.sum_to_grid(phi ** 4, o))
            if self.has_repulsion:
                dF += physics.repulsion_term(phi, W.gather(Q, o), m.kappa, m.lam)
        rate = -dF
        if self.has_adhesion:
            LS = W.sum_to_grid(lap, o)
            P -= 2.0 * m.omega * m.lam * (W.sum_to_grid(phi, o) * LS
                                          - W.sum_to_grid(phi * lap, o))
            adhesion = 2.0 * m.omega * m.lam * (W.gather(LS, o) - lap)
            rate += adhesion - 2.0 * m.lam * self.stab * lap
            dF -= adhesion
        stress = None
        if self.has_active_stress:
            stress = (W.sum_to_grid(Dxx[:, None, None] * phi, o),
                      W.sum_to_grid(Dxy[:, None, None] * phi, o))
        if self.velocity == "local":
            F = self._forces_field(None, *stress) if stress else None
            px, py = physics.polar_unit(theta) if self.has_polar else (None, None)
            rate -= physics.pointwise_advection(
                dF - 2.0 * m.gamma * m.lam * lap, cg.irfft2(cg.ikx * phih),
                cg.irfft2(cg.iky * phih), phi, px, py, m.alpha,
                None if F is None else (W.gather(F[0], o), W.gather(F[1], o)), m.xi)
            Nh = cg.rfft2(rate)
            vcx, vcy = self._com_velocity(phih, Nh)
            return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vcx, vcy=vcy)
        G = self._forces_field(P, *(stress or (None, None)))
        fx, fy = np.zeros(self.n), np.zeros(self.n)
        if G is not None:
            fx = np.einsum("ijk,ijk->i", phi, W.gather(G[0], o)) * cg.dA
            fy = np.einsum("ijk,ijk->i", phi, W.gather(G[1], o)) * cg.dA
        Nh = cg.rfft2(rate)
        vx, vy = self._velocities(phi, fx, fy, theta, v_prev, (False,), 0)
        if self.advect == "explicit":
            Nh -= (cg.ikx * vx[:, None, None] + cg.iky * vy[:, None, None]) * phih
        return Rates(Nh=Nh, phi=phi, area=area, Dxx=Dxx, Dxy=Dxy, vcx=vx, vcy=vy, vx=vx, vy=vy)
