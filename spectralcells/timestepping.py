"""IMEX multistep schemes as coefficient tables, and one generic step.

A scheme advances ``du/dt = L u + N(u)`` by

    sum_{j=0}^{s} a_j u^{n+1-j} = dt [ sum_{j=0}^{s} c_j L u^{n+1-j} + sum_{j=1}^{s} b_j N^{n+1-j} ]

so the only solve is ``(a_0 - c_0 dt L) u^{n+1} = rhs``, diagonal per wavenumber (plus
the rank-one adhesion coupling, see :mod:`spectralcells.model`). Adding a scheme is
adding a table. Multistep schemes start with the first-order member of their family.

Cells can be advected by exact translation instead of an explicit ``V . grad phi``
term (the integrating-factor form of the scheme): each stored level is carried to the
frame of the new level by multiplying its spectrum by ``exp(-i k . d_i)`` before the
rhs is formed, with the step's displacement ``d_i`` extrapolated from the recent cell
velocities at the scheme's order.

A *stabiliser* ``S >= 0`` (``numerics.stabiliser``) splits ``du/dt = (L - S) u + (N(u)
+ S u)``: the implicit side damps every mode by ``S`` more and the explicit side adds it
back at the scheme's extrapolation, so the scheme stays consistent and keeps its order
(the added error is ``S`` times the extrapolation error of ``u``: ``S dt u'`` for SBDF1,
``S dt^2 u''`` for SBDF2). For an explicit term with a stiff real eigenvalue ``-K``,
backward/forward Euler is stable when ``dt K < 2 (1 + dt S)``: the area constraint and
the repulsion (``K`` about 1 per cell at the paper's parameters) no longer bound the
step once ``S`` is of order ``K/2`` (Shen & Yang 2010, *Discrete Contin. Dyn. Syst.* 28,
1669, stabilised semi-implicit schemes for Allen-Cahn-type equations).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import kernels as _kernels

_ONE2 = np.ones((1, 1), complex)   # placeholder shift factors for unshifted levels


@dataclass(frozen=True)
class IMEXScheme:
    name: str
    a: tuple[float, ...]
    b: tuple[float, ...]
    c: tuple[float, ...]
    startup: str | None = None
    description: str = ""

    @property
    def levels(self) -> int:
        """How many past levels (``u^n, u^{n-1}, ...``) a step uses."""
        return len(self.a) - 1

    @property
    def order(self) -> int:
        return len(self.b)


SCHEMES = {
    "sbdf1": IMEXScheme("sbdf1", a=(1.0, -1.0), b=(1.0,), c=(1.0, 0.0),
                        description="backward/forward Euler, first order"),
    "cnab1": IMEXScheme("cnab1", a=(1.0, -1.0), b=(1.0,), c=(0.5, 0.5),
                        description="Crank-Nicolson / forward Euler (start of cnab2)"),
    "sbdf2": IMEXScheme("sbdf2", a=(1.5, -2.0, 0.5), b=(2.0, -1.0), c=(1.0, 0.0, 0.0),
                        startup="sbdf1", description="second-order semi-implicit BDF"),
    "cnab2": IMEXScheme("cnab2", a=(1.0, -1.0), b=(1.5, -0.5), c=(0.5, 0.5),
                        startup="cnab1", description="Crank-Nicolson / Adams-Bashforth 2"),
}


def get_scheme(name: str) -> IMEXScheme:
    try:
        return SCHEMES[name.lower()]
    except KeyError:
        raise ValueError(f"unknown scheme {name!r}; known: {', '.join(SCHEMES)}") from None


@dataclass
class Level:
    """One stored time level: spectrum, explicit rhs, and the cell velocities."""

    uh: np.ndarray
    Nh: np.ndarray
    vx: np.ndarray | None = None
    vy: np.ndarray | None = None
    shifted: bool = False   # already carried to the new level's frame (within a step)


@dataclass
class History:
    """Past levels, newest first (``levels[0]`` is ``u^n``). Part of the state: a
    checkpoint must keep it for a multistep scheme to resume bit for bit."""

    levels: list[Level] = field(default_factory=list)


class Integrator:
    """Applies a scheme to a :class:`spectralcells.model.CellLayer`."""

    def __init__(self, scheme: IMEXScheme, layer, dt: float, translate: bool = False,
                 stabiliser: float = 0.0):
        self.scheme = scheme
        self.layer = layer
        self.dt = float(dt)
        self.translate = translate
        # S: S u moved from the explicit to the implicit side (module docstring)
        self.stabiliser = float(stabiliser)
        self.in_place = False   # see _step_fused; set by the owner of the state
        # levels kept between steps: the new one plus these make a full step
        self.stored_levels = max(scheme.levels, scheme.order) - 1
        self.chain = [scheme]
        while self.chain[-1].startup:
            self.chain.append(get_scheme(self.chain[-1].startup))

    def scheme_for(self, available: int) -> IMEXScheme:
        """The highest-order member of the chain the stored levels allow."""
        for s in self.chain:
            if max(s.levels, s.order) <= available:
                return s
        return self.chain[-1]

    def step(self, history: History, uh, rates) -> np.ndarray:
        """Advance ``uh`` (level n, explicit rates already evaluated) to level n+1.

        ``history`` is updated in place: level n is pushed, old levels dropped."""
        levels = [Level(uh, rates.Nh, rates.vx, rates.vy)] + history.levels
        s = self.scheme_for(len(levels))
        if self._fused(s):
            return self._step_fused(history, levels, s)
        dt = self.dt
        # Implicit terms of past levels, in the frame each level is stored in: L couples
        # cells (rank-one adhesion), so it must act before the per-cell shift,
        # E_i (L u)_i, not (L (E u))_i (the latter made CNAB2 first order).
        Lu = {j: self.layer.apply_L(levels[j - 1].uh) for j in range(1, len(s.a)) if s.c[j]}
        E = None
        if self.translate:
            dx, dy = self._displacement(levels, s.order)
            E = self.layer.grid.shift_factors(dx, dy)
            for lev in levels[: max(s.levels, s.order)]:
                lev.uh = lev.uh * E
                lev.Nh = lev.Nh * E
        S = self.stabiliser
        rhs = dt * s.b[0] * levels[0].Nh
        for j in range(1, len(s.b)):
            rhs += dt * s.b[j] * levels[j].Nh
        for j in range(1, len(s.a)):
            rhs -= s.a[j] * levels[j - 1].uh
            if s.c[j]:
                rhs += dt * s.c[j] * (Lu[j] * E if E is not None else Lu[j])
        if S:
            # explicit + S u at the scheme's extrapolation, implicit - S u at its weights
            for j in range(len(s.b)):
                rhs += dt * s.b[j] * S * levels[j].uh
            for j in range(1, len(s.c)):
                if s.c[j]:
                    rhs -= dt * s.c[j] * S * levels[j - 1].uh
        new = self.layer.grid.drop_nyquist(self.layer.solve(s.a[0] + s.c[0] * dt * S,
                                                            s.c[0] * dt, rhs))
        history.levels = levels[: self.stored_levels]
        return new

    def _fused(self, s: IMEXScheme) -> bool:
        """The fused path needs numba, a layer with the in-place solve, and no implicit
        operator on past levels (SBDF; CNAB takes the generic path)."""
        return (_kernels.AVAILABLE and getattr(self.layer, "fused", False)
                and not any(s.c[1:]))

    def _step_fused(self, history: History, levels, s: IMEXScheme) -> np.ndarray:
        """:meth:`step` in two passes over the spectra: ``rhs = sum_j E (-a_{j+1} u_j +
        dt b_j N_j)`` with the translation ``E`` built on the fly, then the in-place
        solve. Only levels kept in the history are shifted into new arrays."""
        dt = self.dt
        grid = self.layer.grid
        used = max(s.levels, s.order)
        ex = ey = None
        if self.translate:
            ex, ey = grid.shift_axes(*self._displacement(levels, s.order))
            for lev in levels[: min(used, self.stored_levels)]:
                u, N = np.empty_like(lev.uh), np.empty_like(lev.Nh)
                _kernels.shift_into(u, lev.uh, ex, ey)
                _kernels.shift_into(N, lev.Nh, ex, ey)
                lev.uh, lev.Nh = u, N
                lev.shifted = True
        # one-step schemes: the new level overwrites the old one (each element of the
        # rhs reads only the same element of u^n), which nothing keeps
        rhs = levels[0].uh if self.in_place and not levels[0].shifted else \
            np.empty_like(levels[0].uh)
        rank1 = getattr(self.layer, "lin_rank1", None) is not None
        total = np.empty(rhs.shape[1:], rhs.dtype)
        nterms = max(len(s.a) - 1, len(s.b))
        for j in range(nterms):
            lev = levels[j]
            cu = -s.a[j + 1] if j + 1 < len(s.a) else 0.0
            cN = dt * s.b[j] if j < len(s.b) else 0.0
            if self.stabiliser and j < len(s.b):
                cu += cN * self.stabiliser      # the explicit + S u_j (see step)
            shift = self.translate and not getattr(lev, "shifted", False)
            args = (ex if shift else _ONE2, ey if shift else _ONE2, shift, total,
                    rank1 and j == nterms - 1)
            if rhs is lev.uh:
                _kernels.shift_axpy_inplace(rhs, cu, lev.Nh, cN, *args)
            else:
                _kernels.shift_axpy(rhs, j == 0, lev.uh, cu, lev.Nh, cN, *args)
        for lev in levels:
            lev.shifted = False
        new = self.layer.solve_into(s.a[0] + s.c[0] * dt * self.stabiliser, s.c[0] * dt, rhs,
                                    total if rank1 else None)
        history.levels = levels[: self.stored_levels]
        return new

    def _displacement(self, levels, order):
        lv = levels[0]
        if order >= 2 and len(levels) > 1 and levels[1].vx is not None:
            p = levels[1]
            return (self.dt * (1.5 * lv.vx - 0.5 * p.vx), self.dt * (1.5 * lv.vy - 0.5 * p.vy))
        return self.dt * lv.vx, self.dt * lv.vy
