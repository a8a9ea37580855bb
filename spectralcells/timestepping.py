"""IMEX multistep schemes as coefficient tables, and one generic step.

A scheme advances ``du/dt = L u + N(u)`` by

    sum_{j=0}^{s} a_j u^{n+1-j} = dt [ sum_{j=0}^{s} c_j L u^{n+1-j} + sum_{j=1}^{s} b_j N^{n+1-j} ]

so the only solve is ``(a_0 - c_0 dt L) u^{n+1} = rhs``, diagonal per wavenumber (plus
the rank-one adhesion coupling, see :mod:`spectralcells.model`). Adding a scheme is
adding a table. Multistep schemes start with the first-order member of their family.

A *stabiliser* ``S >= 0`` (``numerics.stabiliser``) splits ``du/dt = (L - S) u + (N(u)
+ S u)``: the implicit side damps every mode by ``S`` more and the explicit side adds it
back at the scheme's extrapolation, so the scheme stays consistent and keeps its order
(the added error is ``S`` times the extrapolation error of ``u``: ``S dt u'`` for SBDF1,
``S dt^2 u''`` for SBDF2). For an explicit term with a stiff real eigenvalue ``-K``,
backward/forward Euler is stable when ``dt K < 2 (1 + dt S)``: the area constraint and
the repulsion (``K`` about 1 per cell at the paper's parameters) no longer bound the
step once ``S`` is of order ``K/2`` (Shen & Yang 2010, *Discrete Contin. Dyn. Syst.* 28,
1669, stabilised semi-implicit schemes for Allen-Cahn-type equations). It is part of
the table too: ``-S`` joins ``L`` in the solve's ``a_0``, ``+S`` the levels'
coefficients (:meth:`IMEXScheme.coefficients`).

:class:`Integrator` writes the step once, for every scheme, layer and backend: the
rhs ``sum_j (-a_{j+1} u^{n-j} + dt b_j N^{n-j} + dt c_{j+1} L u^{n-j})`` from the table
(:meth:`IMEXScheme.coefficients`), then the solve. What it needs of the model is the
layer's (:class:`spectralcells.model.CellLayer`): ``apply_L``, ``implicit_operator``
(the solve's ``d + e 1 1^T``), and the translation hook ``translation``; of the arrays,
the layer's backend (:mod:`spectralcells.backend`: NumPy reference or numba-fused) sums
the terms and solves, in the rhs's last pass where the operator is diagonal.

Cells advected by exact translation (the integrating-factor form of the scheme): the
layer's ``translation`` hook gives the shift into the frame of the new level (each
spectrum times ``exp(-i k . d_i)``, ``d_i`` the step's displacement the layer
extrapolates from the recent cell velocities at the scheme's order); the backend
applies it on the fly to the terms of the rhs, and writes the levels the history keeps
in the new frame in the same pass.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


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

    @property
    def stored_levels(self) -> int:
        """Levels kept between steps: the new one plus these make a full step."""
        return max(self.levels, self.order) - 1

    def coefficients(self, dt: float,
                     stabiliser: float = 0.0) -> list[tuple[float, float, float]]:
        """``(cu, cN, cL)`` of each level ``u^{n-j}``, ``j = 0, 1, ...``: the rhs is
        ``sum_j cu u^{n-j} + cN N^{n-j} + cL L u^{n-j}``. With a stabiliser ``S``
        (module docstring) ``cu`` gains ``+S`` at the explicit weights (``cN S``) and
        ``-S`` at the implicit ones (``-cL S``); the solve's ``a_0`` gains
        ``c_0 dt S``."""
        a, b, c, S = self.a, self.b, self.c, float(stabiliser)
        out = []
        for j in range(max(len(a) - 1, len(b))):
            cu = -a[j + 1] if j + 1 < len(a) else 0.0
            cN = dt * b[j] if j < len(b) else 0.0
            cL = dt * c[j + 1] if j + 1 < len(c) else 0.0
            if S and j < len(b):
                cu += cN * S
            if S and cL:
                cu -= cL * S
            out.append((cu, cN, cL))
        return out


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


@dataclass
class History:
    """Past levels, newest first (``levels[0]`` is ``u^n``). Part of the state: a
    checkpoint must keep it for a multistep scheme to resume bit for bit."""

    levels: list[Level] = field(default_factory=list)


class Integrator:
    """Applies a scheme to a :class:`spectralcells.model.CellLayer`.

    ``ratio``: the new step over the step between the stored levels, when ``scheme``
    is the variable-step form for that ratio (the accuracy guard's doubled step,
    :func:`spectralcells.accuracy.doubled`); it sets the extrapolation of the cells'
    displacement. ``stabiliser``: ``S`` (module docstring)."""

    def __init__(self, scheme: IMEXScheme, layer, dt: float, ratio: float = 1.0,
                 stabiliser: float = 0.0):
        self.scheme = scheme
        self.layer = layer
        self.dt = float(dt)
        self.ratio = float(ratio)
        self.stabiliser = float(stabiliser)
        self.stored_levels = scheme.stored_levels
        # a one-step scheme keeps no level: the new level may overwrite the old one
        # (each element of the rhs reads only the same element of u^n)
        self.in_place = self.stored_levels == 0
        self.chain = [scheme]
        while self.chain[-1].startup:
            self.chain.append(get_scheme(self.chain[-1].startup))
        self._coefficients = {s.name: s.coefficients(self.dt, self.stabiliser)
                              for s in self.chain}
        self._timings: dict | None = None   # :meth:`time_phases`

    def time_phases(self, into: dict | None) -> None:
        """Accumulate the seconds of each step into ``into["integrator"]`` from now on
        (``spectralcells bench``); ``None`` stops."""
        self._timings = into

    def scheme_for(self, available: int) -> IMEXScheme:
        """The highest-order member of the chain the stored levels allow."""
        for s in self.chain:
            if max(s.levels, s.order) <= available:
                return s
        return self.chain[-1]

    def step(self, history: History, uh, rates):
        """Advance ``uh`` (level n, explicit rates already evaluated) to level n+1.

        ``history`` is updated in place: level n is pushed, old levels dropped, the
        kept ones carried into the new level's frame. With a one-step scheme ``uh``
        may be overwritten."""
        t0 = time.perf_counter()
        layer, dt = self.layer, self.dt
        levels = [Level(uh, rates.Nh, rates.vx, rates.vy)] + history.levels
        s = self.scheme_for(len(levels))
        coeffs = self._coefficients[s.name]
        keep = self.stored_levels
        # L couples cells (rank-one adhesion), so it acts on each level in the frame
        # it is stored in, before the per-cell translation: E_i (L u)_i, not
        # (L (E u))_i (the latter made CNAB2 first order)
        Lu = [layer.apply_L(levels[j].uh) if cL else None
              for j, (_, _, cL) in enumerate(coeffs)]
        shift = layer.translation(levels, s.order, dt, self.ratio)
        # every level the history keeps has a term (the tables give each stored level
        # a coefficient), which carries it into the new frame on the way
        assert min(keep, len(levels)) <= len(coeffs)
        xp = layer.ops.xp
        terms, carried = [], []
        for j, (cu, cN, cL) in enumerate(coeffs):
            lev = levels[j]
            if j < keep and shift is not None:
                into = (xp.empty_like(lev.uh), xp.empty_like(lev.Nh))
                carried.append((lev, into))
                terms.append((lev.uh, cu, lev.Nh, cN, True, into))
            else:
                terms.append((lev.uh, cu, lev.Nh, cN, j >= keep))
            if cL:
                terms.append((Lu[j], cL, None, 0.0, True))
        d, e = layer.implicit_operator(s.a[0] + s.c[0] * dt * self.stabiliser, s.c[0] * dt)
        coupled = e is not None
        rhs, total = layer.ops.combine(terms, shift, out=uh if self.in_place else None,
                                       want_total=coupled, diagonal=None if coupled else d)
        for lev, (u_new, N_new) in carried:
            lev.uh, lev.Nh = u_new, N_new
        # the rank-one solve needs the whole rhs (its sum over cells): a pass of its own
        new = layer.ops.solve(rhs, d, e, total) if coupled else rhs
        history.levels = levels[:keep]
        if self._timings is not None:
            self._timings["integrator"] = (self._timings.get("integrator", 0.0)
                                           + time.perf_counter() - t0)
        return new
