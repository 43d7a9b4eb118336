"""Piecewise-McCormick MIQP of the book placement MIBLP (formulation.md §5), and the exact MIBLP.

Variables: x of :mod:`solvers.model` (poses, rotations, vertices, separating lines, mode binaries
z), plus one σ per square monomial (r00², r10², a_{j,d}²), one ω per product a_{j,d}·v_{b,k,d}
(96 for N = 3) with its corner weights λ (4 per cell of its 8 × 4 grid), and the log-encoded
section bits (plain binary, LSB first, one code per gridded scalar, shared; §5.3–§5.4):
z (18) | θ bits per book (12) | a0 bits per pair (18) | a1 bits per pair (18) | v bits (64) = 130.
Objective: f(x; Θ) of §4 (convex quadratic, exact). Constraints: the rows A–L of
:mod:`solvers.model`, evaluated on a small polynomial type so every bilinear monomial is found
and replaced: squares by the selected section's chord σ = (l + u)ξ − lu (big-M per section),
products by the disaggregated corner-λ hull of the selected cell (Σλ = 1, (a, v, ω) = Σλ·corner,
Σ_{λ ∈ cell} λ ≥ 1 − Σ_t(1 − ℓ_t), the same set as §5.3's Σ_{λ ∉ cell} λ ≤ Σ_t(1 − ℓ_t) given Σλ = 1,
with 4 terms a row instead of 124). B and D are bounds. Backend: SCIP through pyscipopt (the
objective enters as t ≥ f, min t; SCIP's NLP is disabled, see MIQPSettings). Warm start (measured,
benchmarks/miqp_results.md): without one SCIP found no feasible point in 60 s on 4/4 instances, so
by default ("mpcc") the MPCC's solution is mapped to binaries and completed by the pinned QP into a
full MIQP solution; "before_scene" does the same from the before-scene; a binaries-only partial
start is the fallback. :func:`solve_exact_miblp` offers the exact MIBLP (nonconvex quadratic rows,
no approximation) to SCIP for a certified global bound.

SCIP options (forwarded verbatim through ``scip_params``): ``"limits/time"``, ``"limits/gap"``,
``"parallel/maxnthreads"``, ``"randomization/randomseedshift"``, ``"numerics/feastol"``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np

from bookshelf_env.instance import Instance
from solvers.guesses import manual_guess
from solvers.model import CORNER_SIGNS, FAMILIES, BookshelfModel, ModelConfig
from solvers.result import SolveResult


# ---- a tiny polynomial type: evaluates model.py's families into monomials ----
class Poly:
    """A polynomial over integer-indexed variables: {sorted index tuple: coefficient}."""

    __slots__ = ("terms",)
    __array_ufunc__ = None  # numpy scalars defer to our reflected operators

    def __init__(self, terms: dict[tuple[int, ...], float] | None = None) -> None:
        self.terms = terms if terms is not None else {}

    @staticmethod
    def var(i: int) -> Poly:
        return Poly({(i,): 1.0})

    @staticmethod
    def _of(other: Any) -> Poly:
        return other if isinstance(other, Poly) else Poly({(): float(other)})

    def __add__(self, other: Any) -> Poly:
        out = dict(self.terms)
        for k, c in Poly._of(other).terms.items():
            out[k] = out.get(k, 0.0) + c
        return Poly(out)

    __radd__ = __add__

    def __neg__(self) -> Poly:
        return Poly({k: -c for k, c in self.terms.items()})

    def __sub__(self, other: Any) -> Poly:
        return self + (-Poly._of(other))

    def __rsub__(self, other: Any) -> Poly:
        return Poly._of(other) + (-self)

    def __mul__(self, other: Any) -> Poly:
        if not isinstance(other, Poly):
            c = float(other)
            return Poly({k: v * c for k, v in self.terms.items()})
        out: dict[tuple[int, ...], float] = {}
        for k1, c1 in self.terms.items():
            for k2, c2 in other.terms.items():
                k = tuple(sorted(k1 + k2))
                out[k] = out.get(k, 0.0) + c1 * c2
        return Poly(out)

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> Poly:
        return self * (1.0 / float(other))

    def __pow__(self, n: int) -> Poly:
        if n != 2:
            raise ValueError(f"Poly supports only ** 2, got ** {n}")
        return self * self

    def clean(self) -> dict[tuple[int, ...], float]:
        """Terms with nonzero coefficients."""
        return {k: c for k, c in self.terms.items() if c != 0.0}


def poly_rows(model: BookshelfModel, theta: np.ndarray | None, families: tuple[str, ...]) -> list[tuple]:
    """Rows of ``families`` as (family, label, terms, lb, ub); Θ numeric, or symbolic when None.

    Symbolic Θ entries are the variables ``n_vars + k``; the objective is not a row (it has cos θ0).
    """
    n = model.layout.n_vars
    xs = [Poly.var(i) for i in range(n)]
    th = [Poly.var(n + k) for k in range(model.theta_size)] if theta is None else np.asarray(theta, float)
    return [(r.family, r.label, Poly._of(r.expr).clean(), r.lb, r.ub) for r in model.rows(xs, th, families)]


# ---- grids (§5.1) ----
@dataclass(frozen=True)
class GridConfig:
    """Section grids of the gridded scalars. Defaults: the paper's code (formulation.md §5.1)."""

    theta_sections: int = 8  # per book, on [−π/2, π/2]
    theta_overlap: float = 0.05  # rad added at both ends of every θ section
    a_sections: int = 8  # per (pair, component), on [−1, 1]
    a_overlap: float = 0.05  # added at both ends of every a section
    v_sections: int = 4  # per (book, vertex, dim), on the shelf; outer ends extended by δ (bin_offset)

    def __post_init__(self) -> None:
        for name in ("theta_sections", "a_sections", "v_sections"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 2 or v & (v - 1):
                raise ValueError(f"GridConfig.{name} must be a power of two >= 2, got {v!r}")
        for name in ("theta_overlap", "a_overlap"):
            v = getattr(self, name)
            if not np.isfinite(v) or not 0 <= v < 0.5:
                raise ValueError(f"GridConfig.{name} must be in [0, 0.5), got {v!r}")

    def theta(self) -> np.ndarray:
        """(S, 2) θ sections."""
        s, e = self.theta_sections, self.theta_overlap
        q = np.arange(s)
        return np.stack([-np.pi / 2 + q * np.pi / s - e, -np.pi / 2 + (q + 1) * np.pi / s + e], axis=1)

    def a(self) -> np.ndarray:
        s, e = self.a_sections, self.a_overlap
        q = np.arange(s)
        return np.stack([-1 + 2 * q / s - e, -1 + 2 * (q + 1) / s + e], axis=1)

    def v(self, lo: float, hi: float, delta: float) -> np.ndarray:
        edges = np.linspace(lo, hi, self.v_sections + 1)
        out = np.stack([edges[:-1], edges[1:]], axis=1)
        out[0, 0] -= delta
        out[-1, 1] += delta
        return out


def cos_sin_boxes(sections: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of r00 = cos θ and r10 = sin θ over each θ section (§5.1 table)."""
    lo, hi = sections[:, 0], sections[:, 1]
    c = np.stack([np.minimum(np.cos(lo), np.cos(hi)), np.maximum(np.cos(lo), np.cos(hi))], axis=1)
    c[(lo <= 0) & (hi >= 0), 1] = 1.0
    s = np.stack([np.sin(lo), np.sin(hi)], axis=1)
    s[lo <= -np.pi / 2, 0] = -1.0
    s[hi >= np.pi / 2, 1] = 1.0
    return c, s


def first_section(value: float, sections: np.ndarray) -> int:
    """The first section containing ``value`` (§5.4's rule); the nearest one if none does."""
    inside = np.nonzero((sections[:, 0] <= value) & (value <= sections[:, 1]))[0]
    if len(inside):
        return int(inside[0])
    return int(np.argmin(np.maximum(sections[:, 0] - value, value - sections[:, 1])))


@dataclass(frozen=True)
class BitGroup:
    """One log-encoded gridded scalar: bits [offset, offset + n_bits) of the binary vector."""

    name: str  # "theta.b0", "a0.j3", "v.b1.v2.y"
    offset: int
    n_bits: int
    sections: np.ndarray  # (2**n_bits, 2) of the scalar the code is read from (θ, a or v)


class BinaryLayout:
    """The integer vector y ∈ {0,1}^130 (N = 3) of §5.4 and its gridded scalars."""

    def __init__(self, model: BookshelfModel, grid: GridConfig | None = None) -> None:
        self.model, self.grid = model, grid or GridConfig()
        lay, c, g = model.layout, model.config, self.grid
        self.n_z = lay.n_binaries
        groups: list[BitGroup] = []
        # var index -> (group number, (S, 2) box table of that variable per section)
        self.var_boxes: dict[int, tuple[int, np.ndarray]] = {}
        off = self.n_z
        th = g.theta()
        cbox, sbox = cos_sin_boxes(th)
        nb = int(np.log2(g.theta_sections))
        for b in range(lay.n_bodies):
            groups.append(BitGroup(f"theta.b{b}", off, nb, th))
            self.var_boxes[lay.book(b, "r00")] = (len(groups) - 1, cbox)
            self.var_boxes[lay.book(b, "r10")] = (len(groups) - 1, sbox)
            off += nb
        asec, na = g.a(), int(np.log2(g.a_sections))
        for d in (0, 1):
            for j in range(lay.n_pairs):
                groups.append(BitGroup(f"a{d}.j{j}", off, na, asec))
                self.var_boxes[lay.pair(j, f"a{d}")] = (len(groups) - 1, asec)
                off += na
        vx = g.v(c.left, c.right, c.bin_offset)
        vy = g.v(0.0, c.shelf_height, c.bin_offset)
        nv = int(np.log2(g.v_sections))
        for b in range(lay.n_bodies):
            for k in range(1, len(CORNER_SIGNS) + 1):
                for dim, sec in (("x", vx), ("y", vy)):
                    groups.append(BitGroup(f"v.b{b}.v{k}.{dim}", off, nv, sec))
                    self.var_boxes[lay.book(b, f"v{k}{dim}")] = (len(groups) - 1, sec)
                    off += nv
        self.groups = tuple(groups)
        self.n_bits = off
        self._section_matrix = np.zeros((len(groups), self.n_bits), dtype=np.int64)
        for gi, gr in enumerate(groups):
            self._section_matrix[gi, gr.offset : gr.offset + gr.n_bits] = 1 << np.arange(gr.n_bits)

    def group_literals(self, group: int, q: int) -> list[tuple[int, int]]:
        """(bit index, wanted value) of section q's literals, LSB first."""
        gr = self.groups[group]
        return [(gr.offset + t, (q >> t) & 1) for t in range(gr.n_bits)]

    def sections(self, bits: np.ndarray) -> np.ndarray:
        """Section index of every group for a binary vector (plain binary, LSB first)."""
        return self._section_matrix @ np.asarray(bits, dtype=np.int64)

    def encode(self, x: np.ndarray) -> np.ndarray:
        """The 130-vector of a model solution x: z rounded, each scalar's first containing section."""
        lay = self.model.layout
        x = np.asarray(x, dtype=float)
        bits = np.zeros(self.n_bits, dtype=np.int8)
        bits[: self.n_z] = np.rint(np.clip(x[lay.z_slice], 0, 1))
        for gi, gr in enumerate(self.groups):
            name = gr.name
            if name.startswith("theta"):
                b = int(name.split(".b")[1])
                value = np.arctan2(x[lay.book(b, "r10")], x[lay.book(b, "r00")])
            elif name.startswith("a"):
                d, j = int(name[1]), int(name.split(".j")[1])
                value = x[lay.pair(j, f"a{d}")]
            else:
                _, b, k, dim = name.split(".")
                value = x[lay.book(int(b[1:]), f"v{k[1:]}{dim}")]
            q = first_section(float(value), gr.sections)
            for idx, bit in self.group_literals(gi, q):
                bits[idx] = bit
        return bits

    def box(self, var: int, q: np.ndarray) -> tuple[float, float]:
        """(lo, hi) of a gridded variable given the section indices q of all groups."""
        group, table = self.var_boxes[var]
        lo, hi = table[q[group]]
        return float(lo), float(hi)


@dataclass(frozen=True)
class Monomials:
    """The bilinear structure of the rows: which squares and products the reformulation replaces."""

    squares: tuple[int, ...]  # variable index ξ of each σ = ξ²
    products: tuple[tuple[int, int], ...]  # (a index, v index) of each ω = a·v


def bilinear_monomials(model: BookshelfModel, layout: BinaryLayout, rows: list[tuple]) -> Monomials:
    """Squares and products of continuous variables in ``rows`` (ordered by first appearance)."""
    squares: dict[int, None] = {}
    products: dict[tuple[int, int], None] = {}
    n_cont = model.layout.z_start
    for _, label, terms, _, _ in rows:
        for key in terms:
            xs = [i for i in key if i < n_cont]
            if len(xs) < 2:
                continue
            if len(xs) > 2 or len(key) > 2:
                raise NotImplementedError(f"row {label}: monomial {key} has degree > 2")
            i, j = xs
            if i not in layout.var_boxes or j not in layout.var_boxes:
                raise NotImplementedError(f"row {label}: monomial {key} has an ungridded factor")
            if i == j:
                squares[i] = None
                continue
            gi, gj = layout.groups[layout.var_boxes[i][0]].name, layout.groups[layout.var_boxes[j][0]].name
            if gi.startswith("a") and gj.startswith("v"):
                products[(i, j)] = None
            elif gj.startswith("a") and gi.startswith("v"):
                products[(j, i)] = None
            else:
                raise NotImplementedError(f"row {label}: product {key} is not a·v")
    return Monomials(tuple(squares), tuple(products))


def corner_weights(a: float, v: float, w: float, al: float, ah: float, vl: float, vh: float) -> np.ndarray:
    """λ over the corners (al, vl), (al, vh), (ah, vl), (ah, vh) with Σλ·(a_c, v_c, a_c v_c) = (a, v, w).

    Bilinear interpolation weights reproduce (a, v, a·v); moving t along (+1, −1, −1, +1), which
    keeps both marginals, adds t·Δa·Δv to ω. Inside the McCormick envelope the result is ≥ 0.
    """
    da, dv = max(ah - al, 1e-12), max(vh - vl, 1e-12)
    alpha, beta = np.clip((a - al) / da, 0, 1), np.clip((v - vl) / dv, 0, 1)
    lam = np.array([(1 - alpha) * (1 - beta), (1 - alpha) * beta, alpha * (1 - beta), alpha * beta])
    lam += (w - a * v) / (da * dv) * np.array([1.0, -1.0, -1.0, 1.0])
    lam = np.clip(lam, 0.0, 1.0)
    return lam / lam.sum()


def chord(lo: float, hi: float) -> tuple[float, float]:
    """(k, b) of the secant σ = kξ + b of ξ² on [lo, hi]."""
    return lo + hi, -lo * hi


# ---- settings and the SCIP model ----
WARM_STARTS = ("none", "before_scene", "mpcc")


def _add_row(m: Any, expr: Any, lb: float, ub: float, name: str) -> None:
    """Add ``lb ≤ expr ≤ ub`` to a SCIP model: one equality, or the finite sides as inequalities."""
    if lb == ub:
        m.addCons(expr == lb, name=name)
        return
    if lb > -np.inf:
        m.addCons(expr >= lb, name=f"{name}:lb")
    if ub < np.inf:
        m.addCons(expr <= ub, name=f"{name}:ub")


@dataclass(frozen=True)
class MIQPSettings:
    """Settings of :class:`MIQPSolver` (and of :func:`solve_exact_miblp`)."""

    time_limit: float = 60.0  # s, SCIP wall clock
    gap: float = 1e-2  # relative MIP gap (the paper's Gurobi MIPGap)
    threads: int = 1  # SCIP parallel/maxnthreads (SCIP itself is mostly single-threaded)
    # starting solution: "before_scene" maps the before-scene to modes and sections, "mpcc" solves
    # the MPCC from the manual guess and maps its solution; either binary vector is completed by the
    # pinned QP into a full MIQP solution (a partial one, binaries only, if that QP is infeasible)
    warm_start: Literal["none", "before_scene", "mpcc"] = "mpcc"
    seed: int = 0  # SCIP randomization/randomseedshift
    verbose: bool = False
    scip_params: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim

    def __post_init__(self) -> None:
        if not np.isfinite(self.time_limit) or self.time_limit <= 0:
            raise ValueError(f"MIQPSettings.time_limit must be positive seconds, got {self.time_limit!r}")
        if not np.isfinite(self.gap) or not 0 <= self.gap < 1:
            raise ValueError(f"MIQPSettings.gap must be in [0, 1), got {self.gap!r}")
        if not isinstance(self.threads, int) or self.threads < 1:
            raise ValueError(f"MIQPSettings.threads must be an int >= 1, got {self.threads!r}")
        if self.warm_start not in WARM_STARTS:
            raise ValueError(f"MIQPSettings.warm_start must be one of {WARM_STARTS}, got {self.warm_start!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"MIQPSettings.seed must be an int >= 0, got {self.seed!r}")
        if not isinstance(self.scip_params, Mapping):
            raise ValueError(f"MIQPSettings.scip_params must be a mapping, got {type(self.scip_params)}")


def _scip_model(settings: MIQPSettings):
    import pyscipopt

    m = pyscipopt.Model()
    if not settings.verbose:
        m.hideOutput()
    m.setParam("limits/time", float(settings.time_limit))
    m.setParam("limits/gap", float(settings.gap))
    m.setParam("parallel/maxnthreads", int(settings.threads))
    m.setParam("randomization/randomseedshift", int(settings.seed))
    m.setParam("heuristics/completesol/maxunknownrate", 1.0)  # a binaries-only start is completed
    # SCIP's NLP (its bundled IPOPT) is off: the MIQP's one convex quadratic row is handled by cuts,
    # and with casadi's IPOPT loaded in the same process we saw heap corruption ("corrupted size vs.
    # prev_size") twice in runs that used both, none since with the NLP disabled
    m.setParam("nlp/disable", True)
    for k, v in settings.scip_params.items():
        m.setParam(k, v)
    return m


def _add_x(m, model: BookshelfModel) -> list:
    lay = model.layout
    lb, ub = model.bounds()
    xs = []
    for i, name in enumerate(lay.names):
        vtype = "B" if i >= lay.z_start else "C"
        xs.append(m.addVar(name=name, vtype=vtype, lb=float(lb[i]), ub=float(ub[i])))
    return xs


def _add_objective(m, model: BookshelfModel, xs: list, theta: np.ndarray):
    """min t with t ≥ f(x; Θ) (SCIP objectives are linear)."""
    import pyscipopt

    f = model.objective([Poly.var(i) for i in range(len(xs))], theta).clean()
    t = m.addVar(name="objective", lb=None, ub=None)
    expr = pyscipopt.quicksum(c * _monomial(xs, k) for k, c in f.items() if k) + f.get((), 0.0)
    m.addCons(expr <= t, name="epigraph")
    m.setObjective(t, "minimize")
    return t


def _monomial(xs: list, key: tuple[int, ...]):
    out = 1.0
    for i in key:
        out = out * xs[i]
    return out


def _status(m) -> str:
    return str(m.getStatus())


@dataclass
class _MIQPHandles:
    """A built SCIP model and the variables the start and the result need."""

    m: Any
    xs: list
    bits: list
    sigma: dict
    omega: dict
    lambdas: dict
    t: Any
    model: BookshelfModel
    layout: BinaryLayout


class MIQPSolver:
    """The full piecewise-McCormick MIQP (§5) solved whole by SCIP; ``solve(instance) -> SolveResult``.

    ``binaries`` of the result is the 130-vector (§5.4); ``x`` the model solution (McCormick
    point: exact families are violated by a few px, §10.4); ``extras`` has the bounds and gap.
    """

    def __init__(
        self,
        settings: MIQPSettings | None = None,
        model_config: ModelConfig | None = None,
        grid: GridConfig | None = None,
    ) -> None:
        self.settings = settings or MIQPSettings()
        self.model_config = model_config or ModelConfig()
        self.grid = grid or GridConfig()
        self._mpcc: Any = None
        self._pinned: Any = None

    def model_for(self, instance: Instance) -> BookshelfModel:
        """The MIBLP for the instance's N and shelf."""
        return BookshelfModel.for_instance(instance, self.model_config)

    @cached_property
    def _families(self) -> tuple[str, ...]:
        return tuple(f for f in FAMILIES if f not in ("B", "D"))  # B, D are bounds

    def build(self, instance: Instance):
        """The SCIP model for ``instance`` and handles (xs, bits, layout)."""
        import pyscipopt

        model = self.model_for(instance)
        layout = BinaryLayout(model, self.grid)
        theta = instance.theta
        rows = poly_rows(model, theta, self._families)
        mono = bilinear_monomials(model, layout, rows)
        m = _scip_model(self.settings)
        xs = _add_x(m, model)
        lay = model.layout
        # section bits beyond z (the z are the model's own binaries)
        bits = list(xs[lay.z_start : lay.n_vars])
        bits += [m.addVar(name=f"bit{i}", vtype="B") for i in range(layout.n_z, layout.n_bits)]

        def off(group: int, q: int):
            """Σ_t (1 − ℓ_t): 0 iff section q of the group is selected."""
            return pyscipopt.quicksum(
                (1 - bits[i]) if want else bits[i] for i, want in layout.group_literals(group, q)
            )

        lb, ub = model.bounds()
        # ---- squares: chord of the selected section, big-M from the variable bounds ----
        sigma = {}
        for i in mono.squares:
            group, table = layout.var_boxes[i]
            s_hi = max(lb[i] ** 2, ub[i] ** 2)
            s = m.addVar(name=f"sq[{lay.names[i]}]", lb=0.0, ub=s_hi)
            sigma[i] = s
            for q, (lo, hi) in enumerate(table):
                k, b0 = chord(lo, hi)
                big_s = s_hi + abs(k) * max(abs(lb[i]), abs(ub[i])) + abs(b0)
                big_x = max(ub[i] - lo, hi - lb[i], 0.0)
                o = off(group, q)
                m.addCons(s - k * xs[i] - b0 <= big_s * o)  # σ = kξ + b on the section
                m.addCons(s - k * xs[i] - b0 >= -big_s * o)
                if lo > lb[i]:
                    m.addCons(xs[i] >= lo - big_x * o)  # ξ in the section
                if hi < ub[i]:
                    m.addCons(xs[i] <= hi + big_x * o)
        # ---- products: disaggregated corner-λ hull over the 8 × 4 cells ----
        omega, lambdas = {}, {}
        for p, (ia, iv) in enumerate(mono.products):
            ga, ta = layout.var_boxes[ia]
            gv, tv = layout.var_boxes[iv]
            w = m.addVar(name=f"prod{p}", lb=None, ub=None)
            omega[(ia, iv)] = w
            lam_all, sa, sv, sw = [], [], [], []
            lambdas[(ia, iv)] = lam_all
            for qa, (al, ah) in enumerate(ta):
                for qv, (vl, vh) in enumerate(tv):
                    cell = []
                    for ca in (al, ah):
                        for cv in (vl, vh):
                            lam = m.addVar(name=f"lam{p}_{qa}_{qv}", lb=0.0, ub=1.0)
                            cell.append(lam)
                            sa.append(ca * lam)
                            sv.append(cv * lam)
                            sw.append(ca * cv * lam)
                    lam_all += cell
                    # the cell's weights carry all the mass when its literals are all on
                    m.addCons(pyscipopt.quicksum(cell) >= 1 - off(ga, qa) - off(gv, qv))
            m.addCons(pyscipopt.quicksum(lam_all) == 1)
            m.addCons(xs[ia] == pyscipopt.quicksum(sa))
            m.addCons(xs[iv] == pyscipopt.quicksum(sv))
            m.addCons(w == pyscipopt.quicksum(sw))
        # ---- the model's rows A, C, E–L with monomials replaced ----
        for fam, label, terms, rlb, rub in rows:
            expr = 0.0
            for key, c in terms.items():
                if len(key) == 0:
                    expr = expr + c
                elif len(key) == 1:
                    expr = expr + c * xs[key[0]]
                elif key[0] == key[1]:
                    expr = expr + c * sigma[key[0]]
                else:
                    pk = key if key in omega else (key[1], key[0])
                    expr = expr + c * omega[pk]
            _add_row(m, expr, rlb, rub, f"{fam}:{label}")
        t = _add_objective(m, model, xs, theta)
        return _MIQPHandles(m, xs, bits, sigma, omega, lambdas, t, model, layout)

    def start_bits(
        self, instance: Instance, model: BookshelfModel, layout: BinaryLayout
    ) -> np.ndarray | None:
        """The binary start of ``settings.warm_start`` (None for "none" or without a before-scene)."""
        if self.settings.warm_start == "none" or instance.before_placement is None:
            return None
        if self.settings.warm_start == "before_scene":
            return layout.encode(manual_guess(model, instance))
        from solvers.mpcc import MPCCSolver

        if self._mpcc is None:
            self._mpcc = MPCCSolver(model_config=self.model_config)
        res = self._mpcc.solve(instance, "manual")
        return None if res.x is None else layout.encode(res.x)

    def _start(self, h: _MIQPHandles, instance: Instance, bits: np.ndarray) -> str:
        """Give SCIP a start: the pinned QP's full solution, else the binaries alone."""
        from solvers.pinned_qp import PinnedQP

        if self._pinned is None:
            self._pinned = PinnedQP(model_config=self.model_config, grid=self.grid)
        qp = self._pinned.solve(instance, bits)
        m = h.m
        if qp.found:
            st = self._pinned.structure(instance)
            u = qp.extras["u"]
            sol = m.createSol()
            for i, var in enumerate(h.xs):
                m.setSolVal(sol, var, float(qp.x[i]))
            for s_idx, i in enumerate(st.squares):
                m.setSolVal(sol, h.sigma[i], float(u[st.nx + s_idx]))
            qsec = h.layout.sections(bits)
            nv_sec = self.grid.v_sections
            for k, (ia, iv) in enumerate(st.products):
                ta, tv = h.layout.var_boxes[ia][1], h.layout.var_boxes[iv][1]
                qa, qv = qsec[h.layout.var_boxes[ia][0]], qsec[h.layout.var_boxes[iv][0]]
                (al, ah), (vl, vh) = ta[qa], tv[qv]
                a, v = qp.x[ia], qp.x[iv]
                w = st.product_value(u, k, (al, ah, vl, vh))
                lam = corner_weights(a, v, w, al, ah, vl, vh)
                cell = qa * nv_sec + qv
                corners = h.lambdas[(ia, iv)]
                for c in range(4):
                    m.setSolVal(sol, corners[4 * cell + c], float(lam[c]))
                m.setSolVal(sol, h.omega[(ia, iv)], w)
            for var, value in zip(h.bits, bits, strict=True):
                m.setSolVal(sol, var, float(value))
            m.setSolVal(sol, h.t, float(qp.objective))
            if m.addSol(sol, free=True):
                return "full"
        sol = m.createPartialSol()
        for var, value in zip(h.bits, bits, strict=True):
            m.setSolVal(sol, var, float(value))
        m.addSol(sol)
        return "partial"

    def solve(self, instance: Instance, guess: Any = None, trial: int = 1) -> SolveResult:
        """Solve the MIQP of ``instance``; ``guess``, a 130-vector, overrides ``settings.warm_start``."""
        start = time.perf_counter()
        h = self.build(instance)
        start_bits = None
        if guess is not None:
            start_bits = np.asarray(guess, dtype=int)
            if start_bits.shape != (h.layout.n_bits,):
                raise ValueError(
                    f"a MIQP start must be a {h.layout.n_bits}-vector of bits, got {start_bits.shape}"
                )
        else:
            start_bits = self.start_bits(instance, h.model, h.layout)
        start_kind = "none" if start_bits is None else self._start(h, instance, start_bits)
        build_time = time.perf_counter() - start
        h.m.optimize()
        res = _scip_result(h.m, h.xs, h.model, instance, start, build_time, trial, bits=h.bits)
        res.extras["start"] = start_kind
        return res


def _scip_result(
    m,
    xs,
    model: BookshelfModel,
    instance: Instance,
    start: float,
    build_time: float,
    trial: int,
    bits: list | None,
) -> SolveResult:
    status = _status(m)
    extras = {
        "build_time": build_time,
        "primal_bound": float(m.getPrimalbound()),
        "dual_bound": float(m.getDualbound()),
        "gap": float(m.getGap()),
        "nodes": int(m.getNNodes()),
    }
    solver_time = float(m.getSolvingTime())
    if m.getNSols() == 0:
        return SolveResult(
            False,
            None,
            None,
            status,
            trials=trial,
            wall_time=time.perf_counter() - start,
            solver_time=solver_time,
            extras=extras,
        )
    sol = m.getBestSol()
    x = np.array([m.getSolVal(sol, v) for v in xs])
    lay = model.layout
    x[lay.z_slice] = np.rint(np.clip(x[lay.z_slice], 0, 1))
    binaries = None
    if bits is not None:
        binaries = np.rint(np.clip([m.getSolVal(sol, v) for v in bits], 0, 1)).astype(np.int8)
    violations = model.max_violation(x, instance.theta)
    return SolveResult(
        found=True,
        placement=model.placement(x),
        objective=float(model.objective(x, instance.theta)),
        status=status,
        trials=trial,
        wall_time=time.perf_counter() - start,
        solver_time=solver_time,
        binaries=binaries,
        x=x,
        max_violation=max(v for k, v in violations.items() if k in FAMILIES),
        violations=violations,
        extras=extras,
    )


def solve_exact_miblp(
    instance: Instance,
    settings: MIQPSettings | None = None,
    model_config: ModelConfig | None = None,
    start: np.ndarray | None = None,
) -> SolveResult:
    """The exact MIBLP (nonconvex quadratic rows A–L, no McCormick) solved globally by SCIP.

    ``extras`` carries ``primal_bound``, ``dual_bound`` (a certified lower bound on f) and ``gap``.
    ``start``: an optional model x (e.g. an MPCC solution) given to SCIP as a starting solution.
    """
    settings = settings or MIQPSettings()
    t0 = time.perf_counter()
    model = MIQPSolver(settings, model_config).model_for(instance)
    theta = instance.theta
    m = _scip_model(settings)
    xs = _add_x(m, model)
    for fam, label, terms, rlb, rub in poly_rows(
        model, theta, tuple(f for f in FAMILIES if f not in ("B", "D"))
    ):
        expr = 0.0
        for key, c in terms.items():
            expr = expr + c * _monomial(xs, key)
        _add_row(m, expr, rlb, rub, f"{fam}:{label}")
    t = _add_objective(m, model, xs, theta)
    if start is not None:
        start = np.asarray(start, dtype=float)
        sol = m.createSol()
        for var, value in zip(xs, start, strict=True):
            m.setSolVal(sol, var, float(value))
        m.setSolVal(sol, t, float(model.objective(start, theta)))
        m.addSol(sol, free=True)  # SCIP checks it; a start that fails its check is dropped
    build_time = time.perf_counter() - t0
    m.optimize()
    return _scip_result(m, xs, model, instance, t0, build_time, 1, bits=None)
