"""The piecewise-McCormick relaxation of the MIBLP (formulation.md §5), shared by the MIQP and the pinned QP.

What is here: a tiny polynomial type (:class:`Poly`) that evaluates :mod:`solvers.model`'s rows into
monomials (:func:`poly_rows`), so every bilinear monomial can be found (:func:`bilinear_monomials`:
squares r00², r10², a_{j,d}² and products a_{j,d}·v_{b,k,d}); the section grids of the gridded
scalars (:class:`GridConfig`, §5.1); the log-encoded binary layout of the sections (:class:`BinaryLayout`,
§5.3–§5.4: z (18) | θ bits per book (12) | a0 bits per pair (18) | a1 bits per pair (18) | v bits (64)
= 130 for N = 3); and the two approximations: the chord σ = (l + u)ξ − lu of a square on a section
(:func:`chord`) and the corner weights λ of a product on a cell (:func:`corner_weights`).
:mod:`solvers.miqp` builds the whole MIQP from these; :mod:`solvers.pinned_qp` the QP of one binary vector.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from solvers.model import CORNER_SIGNS, BookshelfModel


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


class PolyRow(NamedTuple):
    """A model row as monomials: ``lb ≤ Σ terms ≤ ub``, enforced when ``gate``'s literals hold (Row.gate)."""

    family: str
    label: str
    terms: dict[tuple[int, ...], float]
    lb: float
    ub: float
    gate: tuple[tuple[int, int], ...]


def poly_rows(model: BookshelfModel, theta: np.ndarray | None, families: tuple[str, ...]) -> list[PolyRow]:
    """Rows of ``families`` as :class:`PolyRow`; Θ numeric, or symbolic when None.

    Symbolic Θ entries are the variables ``n_vars + k`` (k over ``model.extended_theta``'s entries); the
    objective is not a row (it has cos θ0).
    """
    n = model.layout.n_vars
    xs = [Poly.var(i) for i in range(n)]
    if theta is None:  # symbolic Θ, its features (model.extended_theta) parameters of their own
        th = [Poly.var(n + k) for k in range(model.theta_size + model.n_theta_features)]
    else:
        th = np.asarray(theta, float)
    return [
        PolyRow(r.family, r.label, Poly._of(r.expr).clean(), r.lb, r.ub, r.gate)
        for r in model.rows(xs, th, families)
    ]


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


def bilinear_monomials(model: BookshelfModel, layout: BinaryLayout, rows: list[PolyRow]) -> Monomials:
    """Squares and products of continuous variables in ``rows`` (ordered by first appearance)."""
    squares: dict[int, None] = {}
    products: dict[tuple[int, int], None] = {}
    n_cont = model.layout.z_start
    for _, label, terms, *_ in rows:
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
