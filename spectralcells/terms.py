"""The terms of the model, each declared once: its coefficients, its implicit
multiplier, its pointwise coefficients, its energy and its NumPy reference; the forces
and the advection with theirs.

Free energy (Zhang et al. 2020, eqs. 3-6, in the convention of the published code; see
:mod:`spectralcells.physics`) and forces, term by term:

============================  =========================================================
:class:`CahnHilliardBulk`     ``dF/dphi_i = 8 gamma/lam phi_i (1-phi_i)(1-2 phi_i)``
:class:`CahnHilliardGradient` ``dF/dphi_i = -2 gamma lam lap phi_i`` (always implicit)
:class:`Area`                 ``dF/dphi_i = -(4 mu/(pi R^2)) (1 - A_i/(pi R^2)) phi_i``
:class:`Repulsion`            ``dF/dphi_i = (2 kappa/lam) phi_i sum_{j!=i} phi_j^2``
:class:`Adhesion`             ``dF/dphi_i = -2 omega lam sum_{j!=i} lap phi_j``
                              (implicit on the box by default)
:class:`ActiveStress`         ``sigma_D = -zeta sum_i phi_i D_i``, force ``div sigma_D``
:class:`PolarForce`           ``alpha p_i`` per cell (rigid), ``alpha phi_i p_i`` (pointwise)
:class:`Friction`             ``xi V = F``: the mobility ``1/xi`` of both advections
:class:`Advection`            ``V_i . grad phi_i`` (rigid cells, ``model.velocity = "cell"``)
                              or ``v_i . grad phi_i`` (pointwise, ``"local"``, eq. 2)
============================  =========================================================

**The pointwise form.** The fused passes of :mod:`spectralcells.kernels` evaluate, at
each point ``x`` of cell ``i`` with ``f = phi_i(x)``, the sum of the pointwise parts of
the free-energy terms in one form,

    dF_i(x) = c0_i + c1_i f + c2_i f^2 + c3_i f^3 + q f Q + ls LS + l lap phi_i,

``Q = sum_j phi_j^2`` and ``LS = sum_j lap phi_j`` (sums over all cells, ``j = i``
included): a term declares its coefficients in :meth:`Term.pointwise`
(:class:`Pointwise`; ``c`` may differ per cell, ``q, ls, l`` may not), and the kernels
take the sums of all terms' coefficients, so that a new term of this form needs no
edit of the kernels. The interaction pressure ``P = sum_j phi_j dF_int/dphi_j`` of the
terms marked :attr:`Term.interaction` follows from the same coefficients,
``P = q Q^2 + c3 Q4 + ls S LS + l T`` (``Q4 = sum phi^4``, ``S = sum phi``,
``T = sum phi lap phi``; :meth:`Terms.pressure`), so it is not declared again.

A term's :meth:`Term.reference` is its part of ``dF/dphi_i`` as a plain NumPy expression
(the reference path and the tests), and :meth:`Term.energy` its part of ``F`` from the
integrals that the three free-energy evaluations (box, fused box, windows) compute. The
forces and the advection are not free-energy terms; their NumPy references are
:meth:`ActiveStress.reference_hat` and :meth:`ActiveStress.divergence_hat`,
:meth:`PolarForce.reference`, :meth:`Advection.rigid` and :meth:`Advection.pointwise`
(the fused kernels take :attr:`ActiveStress.c`, :meth:`PolarForce.coefficients` and
:attr:`Friction.mobility`).

**Implicit multipliers.** ``-L phih_i = k^2 (d phih_i + r sum_j phih_j)`` with ``(d, r)``
the sum over the implicit terms of :meth:`Term.implicit`; a term taken implicitly is left
out of the explicit pointwise sums (:meth:`Terms.rate_coefficients`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NPOLY = 4   # the pointwise polynomial in phi_i has degree NPOLY - 1


@dataclass(frozen=True)
class Pointwise:
    """A term's part of ``dF/dphi_i`` in the pointwise form (module doc): ``poly``, the
    coefficients ``(c0, c1, c2, c3)`` of ``phi_i``, shape ``(NPOLY,)`` or ``(cell,
    NPOLY)``; ``q``, ``ls``, ``lap`` of ``phi_i Q``, ``LS`` and ``lap phi_i``."""

    poly: np.ndarray = field(default_factory=lambda: np.zeros(NPOLY))
    q: float = 0.0
    ls: float = 0.0
    lap: float = 0.0


@dataclass(frozen=True)
class Fields:
    """What the NumPy references read, on each cell's points ``(cell, ny, nx)``:
    ``phi``, ``lap`` (``lap phi_i``, or ``None`` when no term needs it), ``Q = sum_j
    phi_j^2`` and ``LS = sum_j lap phi_j`` read at the cell's points (``None`` when not
    needed), ``area`` ``(cell,)``."""

    phi: np.ndarray
    area: np.ndarray
    lap: np.ndarray | None = None
    Q: np.ndarray | None = None
    LS: np.ndarray | None = None


@dataclass(frozen=True)
class Integrals:
    """The integrals the free energy is made of: ``well = sum_i int 4 phi_i^2
    (1-phi_i)^2``, ``grad2 = sum_i int |grad phi_i|^2``, ``area`` ``(cell,)``; and with
    more than one cell ``pairs = int (Q^2 - Q4)`` (``2 sum_{i<j} int phi_i^2 phi_j^2``)
    and ``grad_sum = int |grad sum_i phi_i|^2``."""

    well: float
    grad2: float
    area: np.ndarray
    pairs: float = 0.0
    grad_sum: float = 0.0


class Term:
    """One term of the free energy (module doc). Subclasses set the coefficients in
    ``__init__`` and override what applies."""

    name = ""
    interaction = False   # a pair term: enters P, moves rigid cells (velocity = "cell")
    implicit_able = False   # its Fourier multiplier can go to the implicit side
    needs = ()            # what its reference reads of :class:`Fields`: "lap", "Q", "LS"

    def pointwise(self, area) -> Pointwise:
        """Its coefficients in the pointwise form at the cells' areas ``(cell,)``."""
        return Pointwise()

    def implicit(self) -> tuple[float, float]:
        """``(d, r)``: its share of ``-L phih_i = k^2 (d phih_i + r sum_j phih_j)`` when
        taken implicitly (:attr:`implicit_able`)."""
        return 0.0, 0.0

    def reference(self, f: Fields) -> np.ndarray:
        """Its part of ``dF/dphi_i``, ``(cell, ny, nx)``, as a NumPy expression."""
        raise NotImplementedError

    def fourier_rate(self, phih, Sh, k2):
        """Its explicit rate in Fourier space, ``-k^2 (d phih_i + r Sh)`` with ``(d, r)``
        of :meth:`implicit` and ``Sh = sum_j phih_j`` (the box, where every cell is on
        one set of wavenumbers)."""
        d, r = self.implicit()
        return -k2 * (d * phih + r * Sh)

    def energy(self, s: Integrals) -> float:
        """Its part of ``F``."""
        raise NotImplementedError


class CahnHilliardBulk(Term):
    """The double well of eq. 3: ``F = (4 gamma/lam) sum_i int phi_i^2 (1-phi_i)^2``."""

    name = "ch-bulk"

    def __init__(self, gamma, lam):
        self.gamma, self.lam = float(gamma), float(lam)
        self.c = 8.0 * gamma / lam

    def pointwise(self, area):
        # 8 gamma/lam (f - 3 f^2 + 2 f^3)
        return Pointwise(poly=self.c * np.array([0.0, 1.0, -3.0, 2.0]))

    def reference(self, f):
        phi = f.phi
        return self.c * phi * (1.0 - phi) * (1.0 - 2.0 * phi)

    def energy(self, s):
        return self.gamma / self.lam * s.well


class CahnHilliardGradient(Term):
    """The gradient part of eq. 3: ``F = gamma lam sum_i int |grad phi_i|^2``; always
    implicit (the stiff ``2 gamma lam k^2``)."""

    name = "ch-gradient"
    implicit_able = True
    needs = ("lap",)

    def __init__(self, gamma, lam):
        self.c = 2.0 * gamma * lam

    def pointwise(self, area):
        return Pointwise(lap=-self.c)

    def implicit(self):
        return self.c, 0.0

    def reference(self, f):
        return -self.c * f.lap

    def energy(self, s):
        return 0.5 * self.c * s.grad2


class Area(Term):
    """Eq. 4: ``F = mu sum_i (1 - A_i/(pi R^2))^2``, ``A_i = int phi_i^2``."""

    name = "area"

    def __init__(self, mu, R):
        self.mu = float(mu)
        self.a0 = np.pi * R * R

    def coefficient(self, area):
        """``-(4 mu/(pi R^2)) (1 - A_i/(pi R^2))`` per cell."""
        return -(4.0 * self.mu / self.a0) * (1.0 - np.asarray(area) / self.a0)

    def pointwise(self, area):
        poly = np.zeros((len(area), NPOLY))
        poly[:, 1] = self.coefficient(area)
        return Pointwise(poly=poly)

    def reference(self, f):
        return self.coefficient(f.area)[:, None, None] * f.phi

    def energy(self, s):
        return float(np.sum(self.mu * (1.0 - np.asarray(s.area) / self.a0) ** 2))


def bulk_value(gamma, lam, mu, R, area):
    """The uniform ``phi`` of a lone cell's bulk at area ``A_i`` (``area``, per cell):
    where the double well's ``dF/dphi`` balances the area constraint's,
    ``8 gamma/lam (1 - phi)(1 - 2 phi) = (4 mu/(pi R^2)) (1 - A_i/(pi R^2))``, the root
    ``(3 + sqrt(1 + 8 c))/4`` above 1 of a cell squeezed below its area (``c`` the right
    side over ``8 gamma/lam``); 1 for a cell at or above it. A cell that its neighbours
    squeeze to half its area holds ``phi`` near 1.43 at the paper's parameters, 1.5 at
    38 %: the range check's bound follows it (:mod:`spectralcells.guards`)."""
    c = -Area(mu, R).coefficient(area) / CahnHilliardBulk(gamma, lam).c
    return (3.0 + np.sqrt(1.0 + 8.0 * np.maximum(c, 0.0))) / 4.0


class Repulsion(Term):
    """Eq. 5, each pair once: ``F = (kappa/lam) sum_{i<j} int phi_i^2 phi_j^2``."""

    name = "repulsion"
    interaction = True
    needs = ("Q",)

    def __init__(self, kappa, lam):
        self.kappa, self.lam = float(kappa), float(lam)
        self.c = 2.0 * kappa / lam

    def pointwise(self, area):
        # c f (Q - f^2)
        return Pointwise(poly=np.array([0.0, 0.0, 0.0, -self.c]), q=self.c)

    def reference(self, f):
        return self.c * f.phi * (f.Q - f.phi * f.phi)

    def energy(self, s):
        return 0.25 * self.c * s.pairs


class Adhesion(Term):
    """Eq. 6, the paper's double sum: ``F = 2 omega lam sum_{i<j} int grad phi_i . grad
    phi_j``; linear and rank one across cells, implicit on the box by default."""

    name = "adhesion"
    interaction = True
    implicit_able = True
    needs = ("lap", "LS")

    def __init__(self, omega, lam):
        self.c = 2.0 * omega * lam

    def pointwise(self, area):
        # -c (LS - lap phi_i)
        return Pointwise(ls=-self.c, lap=self.c)

    def implicit(self):
        return -self.c, self.c

    def fourier_rate(self, phih, Sh, k2):
        return -(self.c * k2 * (Sh - phih))

    def reference(self, f):
        return -self.c * (f.LS - f.lap)

    def energy(self, s):
        return 0.5 * self.c * (s.grad_sum - s.grad2)


@dataclass(frozen=True)
class ActiveStress:
    """Eq. 8: ``sigma_D = c sum_i phi_i D_i`` with ``c = -zeta``; its force density
    ``div sigma_D`` (eq. 9). ``sigma_D`` is traceless and symmetric (``s_yy = -s_xx``),
    so its ``xx`` and ``xy`` components say all."""

    zeta: float

    @property
    def c(self) -> float:
        return -self.zeta

    def reference_hat(self, phi, Dxx, Dxy, scatter, box):
        """The spectra ``(2, NY, nkx)`` of ``sigma_xx, sigma_xy`` on the box ``box`` from
        the cells' fields ``phi`` and deformation tensors ``Dxx, Dxy`` ``(cell,)``;
        ``scatter``: the geometry's ``sum_i`` of cell fields onto the box."""
        return box.rfft2(np.stack([scatter(Dxx[:, None, None] * phi),
                                   scatter(Dxy[:, None, None] * phi)])) * self.c

    def spectra(self, phih, Dxx, Dxy):
        """``(sigma_xx, sigma_xy)`` spectra from the cells' spectra ``phih`` on the box
        (every cell on one set of wavenumbers: the sum over cells on the spectra)."""
        sxx = self.c * np.einsum("i,ijk->jk", Dxx.astype(phih.real.dtype), phih)
        sxy = self.c * np.einsum("i,ijk->jk", Dxy.astype(phih.real.dtype), phih)
        return sxx, sxy

    @staticmethod
    def divergence_hat(sxx, sxy, grid):
        """The spectrum ``(2, ny, nkx)`` of ``div sigma_D`` from the spectra of its ``xx``
        and ``xy`` components: ``f_x = d_x s_xx + d_y s_xy``, ``f_y = d_x s_xy - d_y
        s_xx``."""
        return np.stack([grid.ikx[0] * sxx + grid.iky * sxy,
                         grid.ikx[0] * sxy - grid.iky * sxx])


@dataclass(frozen=True)
class PolarForce:
    """The polar force, ``alpha p_i`` per cell in the rigid formulation and ``alpha phi_i
    p_i`` pointwise; :meth:`coefficients` the per-cell ``alpha p_i``."""

    alpha: float

    def coefficients(self, theta):
        return self.alpha * np.cos(theta), self.alpha * np.sin(theta)

    @staticmethod
    def reference(phi, ax, ay):
        """The pointwise force density ``alpha phi_i p_i`` ``(cell, ny, nx)`` each, from
        the per-cell ``(ax, ay) =`` :meth:`coefficients`."""
        return ax[:, None, None] * phi, ay[:, None, None] * phi


@dataclass(frozen=True)
class Friction:
    """``xi V = F``: both advections move with the mobility ``1/xi`` (rigid cells ``V_i
    = F_i/xi``; pointwise ``v_i(x) = f(x)/xi``)."""

    xi: float

    @property
    def mobility(self) -> float:
        return 1.0 / self.xi


@dataclass(frozen=True)
class Advection:
    """The advection of each cell's field by its velocity, in both formulations
    (``model.velocity``): rigid cells move with one velocity ``V_i`` each (``"cell"``,
    :meth:`rigid`; or by exact translation, :meth:`spectralcells.model.CellLayer.translation`),
    the pointwise velocity is eq. 2's ``xi v_i = dF/dphi_i grad phi_i + alpha phi_i p_i
    + div sigma_D`` (``"local"``, :meth:`pointwise`)."""

    friction: Friction

    @staticmethod
    def rigid(phih, vx, vy, grid):
        """The spectrum of ``V_i . grad phi_i`` ``(cell, ny, nkx)``: ``phih`` times
        ``i k . V_i``, ``vx, vy`` ``(cell,)``."""
        return (grid.ikx * vx[:, None, None] + grid.iky * vy[:, None, None]) * phih

    def pointwise(self, dF, gx, gy, phi, polar=None, f_active=None):
        """``v_i . grad phi_i`` ``(cell, ny, nx)`` with eq. 2's pointwise velocity:
        ``dF`` the functional derivative ``(cell, ny, nx)``, ``gx, gy`` the gradient of
        ``phi``, ``polar`` the polar force density ``(fx, fy)``
        (:meth:`PolarForce.reference`; ``None``: none), ``f_active`` the active force
        density ``div sigma_D`` as two fields read at each cell's points (``None``:
        none)."""
        return self.advected(*self.velocity(dF, gx, gy, phi, polar, f_active), gx, gy)

    @staticmethod
    def advected(vx, vy, gx, gy):
        """``v . grad phi`` ``(cell, ny, nx)`` from a velocity already evaluated
        (:meth:`velocity`) and the gradient it advects."""
        return vx * gx + vy * gy

    def velocity(self, dF, gx, gy, phi, polar=None, f_active=None):
        """Eq. 2's pointwise velocity ``v_i = xi^-1`` :meth:`force_density` (same
        arguments), ``(vx, vy)`` each ``(cell, ny, nx)``."""
        fx, fy = self.force_density(dF, gx, gy, phi, polar, f_active)
        return fx / self.friction.xi, fy / self.friction.xi

    @staticmethod
    def support_speed(vx, vy, phi, support=None):
        """The largest ``|v_i(x)|`` on the cells' supports ``phi_i > support`` (default
        :data:`spectralcells.kernels.SUPPORT`): the speed whose ``dt`` times is the
        step's largest displacement (:attr:`spectralcells.scene.Time.max_displacement`)."""
        from .kernels import SUPPORT

        s = SUPPORT if support is None else support
        v2 = np.where(phi > s, vx * vx + vy * vy, 0.0)
        return float(np.sqrt(v2.max())) if v2.size else 0.0

    @staticmethod
    def force_density(dF, gx, gy, phi, polar=None, f_active=None):
        """``xi v_i`` of eq. 2, ``(fx, fy)`` each ``(cell, ny, nx)``: the force density
        ``dF grad phi_i + alpha phi_i p_i + div sigma_D`` that moves each point of cell
        ``i`` (arguments as :meth:`pointwise`; ``phi`` is in ``polar`` already)."""
        vx = dF * gx
        vy = dF * gy
        if polar is not None:
            vx += polar[0]
            vy += polar[1]
        if f_active is not None:
            vx += f_active[0]
            vy += f_active[1]
        return vx, vy


class Terms:
    """The model's terms for a layer of ``n`` cells: the free-energy terms whose
    coefficients are nonzero (the pair terms only with more than one cell), the active
    stress, the polar force and the friction. ``implicit``: the names of the terms
    taken implicitly (:attr:`Term.implicit_able`); ``fourier``: of the explicit ones,
    those evaluated in Fourier space (:meth:`Term.fourier_rate`; the box's explicit
    adhesion, which keeps the form whose round-off its unstable mode amplifies).
    ``stabiliser``: a diffusivity ``s``
    whose ``2 lam s lap phi_i`` is added on the implicit side and subtracted on the
    explicit one (no change to the model; the windows' adhesion stabiliser). ``extra``:
    further free-energy terms (a model extension, or a test's)."""

    def __init__(self, model, R, n, implicit=("ch-gradient",), fourier=(), stabiliser=0.0,
                 extra=()):
        m = model
        self.stabiliser = float(stabiliser)
        self.c_stab = 2.0 * m.lam * self.stabiliser
        energy = [CahnHilliardBulk(m.gamma, m.lam), CahnHilliardGradient(m.gamma, m.lam),
                  Area(m.mu, R)]
        if n > 1 and m.kappa != 0.0:
            energy.append(Repulsion(m.kappa, m.lam))
        if n > 1 and m.omega != 0.0:
            energy.append(Adhesion(m.omega, m.lam))
        self.energy_terms = energy + list(extra)
        self.implicit_names = frozenset(t.name for t in self.energy_terms
                                        if t.name in implicit and t.implicit_able)
        self.fourier_names = frozenset(t.name for t in self.energy_terms if t.implicit_able
                                       and t.name in fourier and t.name not in implicit)
        self.stress = ActiveStress(float(m.zeta)) if m.zeta != 0.0 else None
        self.polar = PolarForce(float(m.alpha)) if m.alpha != 0.0 else None
        self.friction = Friction(float(m.xi))
        self.advection = Advection(self.friction)
        self.n = int(n)
        self._pressure = None
        for t in self.energy_terms:
            if t.interaction:
                p = t.pointwise(np.zeros(n))
                if np.ndim(p.poly) > 1 or np.any(np.asarray(p.poly)[:3] != 0.0):
                    raise ValueError(f"term {t.name!r}: a pair term's pointwise part must "
                                     "be c3 f^3 + q f Q + ls LS + l lap (its pressure)")

    def has(self, name) -> bool:
        return any(t.name == name for t in self.energy_terms)

    @property
    def interacting(self) -> bool:
        return any(t.interaction for t in self.energy_terms)

    def explicit_terms(self):
        """The terms of the explicit rate in real space."""
        return [t for t in self.energy_terms
                if t.name not in self.implicit_names and t.name not in self.fourier_names]

    def add_fourier_rate(self, Nh, phih, k2):
        """Adds to ``Nh`` the explicit rate of the :attr:`fourier_names` terms (``phih``
        on the box)."""
        terms = [t for t in self.energy_terms if t.name in self.fourier_names]
        if terms:
            Sh = phih.sum(axis=0)
            for t in terms:
                Nh += t.fourier_rate(phih, Sh, k2)

    # ---- implicit side ------------------------------------------------------------------
    def implicit_multipliers(self) -> tuple[float, float]:
        """``(d, r)``: ``-L phih_i = k^2 (d phih_i + r sum_j phih_j)``."""
        d, r = self.c_stab, 0.0
        for t in self.energy_terms:
            if t.name in self.implicit_names:
                dt, rt = t.implicit()
                d += dt
                r += rt
        return d, r

    # ---- pointwise coefficients of the fused passes -------------------------------------
    @staticmethod
    def _sum(terms, area):
        poly = np.zeros((len(area), NPOLY))
        q = ls = lap = 0.0
        for t in terms:
            p = t.pointwise(area)
            poly += p.poly
            q += p.q
            ls += p.ls
            lap += p.lap
        return poly, q, ls, lap

    def rate_coefficients(self, area):
        """``(poly (cell, NPOLY), q, ls, l)``: the pointwise form of the explicit terms'
        ``dF/dphi_i`` and the stabiliser's explicit part (the explicit rate is minus
        it)."""
        poly, q, ls, lap = self._sum(self.explicit_terms(), area)
        return poly, q, ls, lap + self.c_stab

    def derivative_coefficients(self, area):
        """The same for the whole ``dF/dphi_i`` (the pointwise velocity, eq. 2)."""
        return self._sum(self.energy_terms, area)

    def pressure(self) -> tuple[float, float, float, float]:
        """``(cQQ, cQ4, cSLS, cT)``: ``P = cQQ Q^2 + cQ4 Q4 + cSLS S LS + cT T``, from the
        pair terms' pointwise coefficients (module doc)."""
        if self._pressure is None:
            pairs = [t for t in self.energy_terms if t.interaction]
            poly, q, ls, lap = self._sum(pairs, np.zeros(1))
            self._pressure = (q, float(poly[0, 3]), ls, lap)
        return self._pressure

    # ---- references -----------------------------------------------------------------------
    def reference(self, f: Fields, which="explicit"):
        """``dF/dphi_i`` of the explicit terms (``which = "explicit"``), of all
        (``"all"``) or of the pair terms (``"interaction"``), summed in declaration
        order."""
        terms = {"explicit": self.explicit_terms(), "all": self.energy_terms,
                 "interaction": [t for t in self.energy_terms if t.interaction]}[which]
        out = None
        for t in terms:
            x = t.reference(f)
            out = x if out is None else out + x
        if out is None:
            out = np.zeros_like(f.phi)
        if which == "explicit" and self.c_stab:
            out = out + self.c_stab * f.lap
        return out

    def needs(self, which="explicit"):
        """What the references of the explicit (or ``"all"``) terms read of
        :class:`Fields`."""
        terms = self.explicit_terms() if which == "explicit" else self.energy_terms
        out = {k for t in terms for k in t.needs}
        return out | {"lap"} if which == "explicit" and self.c_stab else out

    def free_energy(self, s: Integrals) -> float:
        return float(sum(t.energy(s) for t in self.energy_terms))
