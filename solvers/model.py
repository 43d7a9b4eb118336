"""The book placement MIBLP as data (formulation.md §3–§4), shared by every reformulation.

Variables, per book b ∈ {0, …, N−1} (stored, left to right) and b = h = N (in hand):
position p = (x, y), rotation entries r00, r01, r10, r11, vertices v1..v4 (14 numbers); per pair
j = (l, r), l < r over 0..N in lexicographic order, a separating line a_j ∈ R², b_j with the left
member on the ≤ side; mode binaries z: 5 per stored book [LL, KL, UP, KR, LR], 3 in hand
[LL, UP, LR] (18 for N = 3).

Objective (constant −K(Θ) dropped): f = Σ_stored ||p_i||² − 2 c_i·p_i + r00_i² − 2 cos θ0_i r00_i.

Families: A vertices = p + R h; B vertices in the shelf; C R is a rotation; D r00 ≥ 0; E a_j
separates pair j; F ||a_j|| = 1; G one mode per book (z binary); H lying right; I upright;
J lying left; K leaning left; L leaning right. Mode rows are relaxed by M(1 − z).

Every family is a function ``(model, x, theta) -> list[Row]`` written only with indexing, +, −
and ×, so ``x`` and ``theta`` may be numpy arrays or casadi SX/MX vectors alike; a row means
``lb ≤ expr ≤ ub`` with numeric bounds. :meth:`BookshelfModel.max_violation` evaluates the
exact rows (z rounded) for a numeric solution vector.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, Literal, NamedTuple

import numpy as np

BOOK_FIELDS = (
    "x", "y", "r00", "r01", "r10", "r11",
    "v1x", "v1y", "v2x", "v2y", "v3x", "v3y", "v4x", "v4y",
)  # fmt: skip
PAIR_FIELDS = ("a0", "a1", "b")
STORED_MODES = ("LL", "KL", "UP", "KR", "LR")
IN_HAND_MODES = ("LL", "UP", "LR")
FAMILIES = ("A", "B", "C", "D", "E", "F", "G", "H", "I", "J", "K", "L")
# Body-frame vertex offsets v1..v4 as multiples of (W/2, H/2), formulation.md §1.
CORNER_SIGNS = ((1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0))
INF = float("inf")
MODEL_PROFILES = ("paper", "physical")  # ModelConfig.profile names (evaluate.py --model)
# the fields ModelConfig.physical() sets (the paper's defaults otherwise), and their values there
PHYSICAL_PRESET: dict[str, Any] = {
    "lean_support": "contact", "lean_friction": 0.04, "lean_com_margin": 1.0, "wall_lean": "contact",
    "solver_margin": 1e-4, "lean_chains": False, "floor_offset": 0.05,
}  # fmt: skip


def worst_violation(violations: dict[str, float]) -> float | None:
    """The largest violation over the families A–L (other keys, e.g. "integrality", are ignored)."""
    return max((v for k, v in violations.items() if k in FAMILIES), default=None)


def gate_table(gates: Sequence[tuple[tuple[int, int], ...]], z_start: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows' gates (``Row.gate``) padded to one width, for solvers with the binaries fixed: (R, G)
    indices into z (x index − ``z_start``; −1 pads) and the values they require."""
    width = max((len(g) for g in gates), default=0)
    gate_z, gate_req = np.full((len(gates), width), -1), np.zeros((len(gates), width))
    for r, gate in enumerate(gates):
        for k, (iz, req) in enumerate(gate):
            gate_z[r, k], gate_req[r, k] = iz - z_start, req
    return gate_z, gate_req


def gates_hold(gate_z: np.ndarray, gate_req: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(R,) whether every literal of each row's gate holds for the 0/1 mode binaries ``z``."""
    return np.all((gate_z < 0) | (z[np.maximum(gate_z, 0)] == gate_req), axis=1)


class Row(NamedTuple):
    """One constraint row ``lb ≤ expr ≤ ub`` of a family.

    ``label`` starts with the row's part of the family and a colon (``"K1:b1.nb.v1>="``): K1, K2,
    K3, L1, L2, L3, H1, I1, J1, or the family letter. ``bilinear`` marks rows with a product of two
    variables (C's unit circle, E, F, and K1 / L1 against a neighbour), the rows a McCormick or
    ADMM reformulation must treat specially; every other row is linear in x for fixed Θ. ``gate``
    lists the mode literals under which a big-M row is enforced (``expr`` already carries their
    slack, M per unmet literal), so a solver with the binaries fixed keeps exactly the rows whose
    literals all hold.
    """

    family: str
    label: str
    expr: Any
    lb: float
    ub: float
    bilinear: bool = False
    # (index of a mode binary in x, required value) per literal: the row holds when all are met
    gate: tuple[tuple[int, int], ...] = ()

    @property
    def part(self) -> str:
        """The sub-family, e.g. ``"K2"``."""
        return self.label.split(":", 1)[0]


@dataclass(frozen=True)
class ModelConfig:
    """Constants of the MIBLP. Defaults are the paper's code (formulation.md §3, §10)."""

    shelf_width: float = 176.0  # px, shelf interior x ∈ [−W_s/2, W_s/2]
    shelf_height: float = 110.0  # px, y ∈ [0, H_s]
    big_m: float = 1e4  # relaxation constant for mode rows when big_m_rule == "constant"
    big_m_rule: Literal["constant", "bounds"] = "constant"  # "bounds": M from variable bounds
    bin_offset: float = 1.5  # px, δ: height / floor-contact / wall-window tolerance
    angle_offset: float = 0.05  # ε_θ on sin θ for upright (|r10| ≤ ε) and lying (|r10| ≥ 1 − ε)
    wall_thickness: float = 7.0  # px, t_w: the left-wall lean window is [L − δ, L + t_w + δ]
    right_wall: Literal["paper", "symmetric"] = "paper"  # [Rt − δ, Rt + δ] or [Rt − t_w − δ, Rt + δ]
    # ---- the physical profile (issue 14; physics-agreement.md), off in the paper's rows ----
    lean_support: Literal["paper", "contact"] = "paper"  # contact: the neighbour's corner on the face
    lean_friction: float | None = None  # μ under a leaning book's pivot; None: no friction rows
    lean_com_margin: float | None = None  # px the centre sits past the pivot, wall leans too; None: K2's
    wall_lean: Literal["paper", "contact"] = "paper"  # contact: the top corner within δ of the wall's face
    solver_margin: float = 0.0  # kept inside the verifier's lines: r00 ≥ it, floor contacts ≤ δ − it (px)
    lean_chains: bool = True  # False: no book leans on a neighbour leaning the same way (K5 / L5)
    floor_offset: float | None = None  # px a resting book may hover (H1–L3 floor rows); None: δ

    @classmethod
    def physical(cls, **overrides: Any) -> ModelConfig:
        """The physical profile: leans need a real contact, friction and a centre of mass past the pivot.

        - ``lean_support="contact"``: the separating line of a lean on a lying neighbour is the
          leaning book's own face (its floor corner on the line too) and the neighbour's *top*
          corner toward it (chosen by the neighbour's mode: v2 / v4 of a left neighbour lying
          left / right, v1 / v3 of a right one) lies on that face below its top corner. The paper's
          rows put the neighbour's v1 / v4 on the line whatever its mode, which for a lying
          neighbour is a floor corner: a phantom support (10 of 17 claimed-but-rejected placements).
        - ``lean_friction=0.04``: the floor holds the pivot, a (n_x + μ n_y) ≤ μ ℓ, in the
          conservative form a (n_x + μ) ≤ μ (Q_y − pivot_y) (n_y ≤ 1, ℓ ≥ the contact's height), with
          μ = 0.4 × pymunk's book–floor 0.1. Solutions sit on this row (leaning further moves the
          others less), and pymunk's rounded corners and the impact of settling into a contact make
          leans at 0.5–0.7 × the statics' friction slide (measured on claimed placements,
          BENCHMARKS.md "The physical model"; tests/test_physical_model.py).
        - ``lean_com_margin=1.0``: the centre of mass 1 px past the pivot toward the lean, wall
          leans included (the paper checks it for neighbour leans only, with no margin). At 0.5 px,
          optima sat on the row and a book leaning on a lying neighbour's corner rolled off it in
          pymunk (5 of 160 ADMM placements with the finish, 1 of 100 MPCC ones; 1 / 0 at 1 px, with
          no fewer verified: BENCHMARKS.md "ADMM under the physical rows").
        - ``wall_lean="contact"``: a wall lean's top corner within δ of the wall's face, not in a
          window t_w = 7 px wide (the physics' walls are faces at ±W_s/2).
        - ``solver_margin=1e-4``: solutions stay that far inside the verifier's lines, which solver
          tolerances otherwise cross: r00 ≥ 1e-4 (IPOPT relaxes bounds by 1e-8, and a lying book at
          cos θ = −1e-8 is "upside down" to ``verify``) and floor contacts 1e-4 px inside their rows.
        - ``floor_offset=0.05``: a resting book's centre within 0.05 px of its resting height, a
          leaning book's pivot within 0.05 px of the floor, not δ = 1.5 px: a support hovering
          0.7 px drops under its leaning neighbour, which then falls into it and slides. On the
          centre this also keeps upright and lying books straight (|θ| ≲ 2 · 0.05 / W).
        - ``lean_chains=False``: no book leans on a neighbour that leans the same way. The friction
          rows are one book's statics; a chain loads the lower book with the upper one's push, and
          measured chains slid where each book alone would hold.
        """
        return cls(**{**PHYSICAL_PRESET, **overrides})

    @classmethod
    def profile(cls, name: str, **overrides: Any) -> ModelConfig:
        """``"paper"`` (the paper's rows, the default) or ``"physical"`` (:meth:`physical`)."""
        if name == "paper":
            return cls(**overrides)
        if name == "physical":
            return cls.physical(**overrides)
        raise ValueError(f"unknown model profile {name!r}; expected one of {MODEL_PROFILES}")

    @property
    def profile_name(self) -> str:
        """``"paper"`` or ``"physical"`` when the profile's fields are its presets, else ``"custom"``."""
        for name in MODEL_PROFILES:
            preset = ModelConfig.profile(name)
            if all(getattr(self, f) == getattr(preset, f) for f in PHYSICAL_PRESET):
                return name
        return "custom"

    def __post_init__(self) -> None:
        for name in ("shelf_width", "shelf_height", "big_m"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"ModelConfig.{name} must be positive and finite, got {value!r}")
        if self.floor_offset is not None and not (np.isfinite(self.floor_offset) and self.floor_offset > 0):
            raise ValueError(
                f"ModelConfig.floor_offset must be None or positive (px), got {self.floor_offset!r}"
            )
        for name in ("bin_offset", "wall_thickness", "solver_margin"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"ModelConfig.{name} must be >= 0 and finite, got {value!r}")
        if not 0 <= self.angle_offset < 1:
            raise ValueError(f"ModelConfig.angle_offset must be in [0, 1), got {self.angle_offset!r}")
        if self.big_m_rule not in ("constant", "bounds"):
            raise ValueError(
                f"ModelConfig.big_m_rule must be 'constant' or 'bounds', got {self.big_m_rule!r}"
            )
        if self.right_wall not in ("paper", "symmetric"):
            raise ValueError(
                f"ModelConfig.right_wall must be 'paper' or 'symmetric', got {self.right_wall!r}"
            )
        for name in ("lean_support", "wall_lean"):
            if getattr(self, name) not in ("paper", "contact"):
                raise ValueError(
                    f"ModelConfig.{name} must be 'paper' or 'contact', got {getattr(self, name)!r}"
                )
        if not isinstance(self.lean_chains, bool):
            raise ValueError(f"ModelConfig.lean_chains must be True or False, got {self.lean_chains!r}")
        if self.lean_friction is not None and not (
            np.isfinite(self.lean_friction) and self.lean_friction > 0
        ):
            raise ValueError(
                f"ModelConfig.lean_friction must be None or positive and finite, got {self.lean_friction!r}"
            )
        if self.lean_com_margin is not None and not (
            np.isfinite(self.lean_com_margin) and self.lean_com_margin >= 0
        ):
            raise ValueError(
                "ModelConfig.lean_com_margin must be None or >= 0 and finite (px), "
                f"got {self.lean_com_margin!r}"
            )

    @property
    def left(self) -> float:
        return -self.shelf_width / 2

    @property
    def right(self) -> float:
        return self.shelf_width / 2


@dataclass(frozen=True)
class Layout:
    """Positions of the named variables in the flat solution vector x."""

    n_books: int  # N stored books; the in-hand book has index N

    def __post_init__(self) -> None:
        if not isinstance(self.n_books, int | np.integer) or self.n_books < 1:
            raise ValueError(f"Layout.n_books must be an int >= 1, got {self.n_books!r}")

    @property
    def in_hand(self) -> int:
        return self.n_books

    @property
    def n_bodies(self) -> int:
        return self.n_books + 1

    @cached_property
    def pairs(self) -> tuple[tuple[int, int], ...]:
        """(l, r) with l < r over books 0..N: (0,1),(0,2),(0,h),(1,2),(1,h),(2,h) for N = 3."""
        n = self.n_bodies
        return tuple((i, k) for i in range(n) for k in range(i + 1, n))

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    @property
    def pair_start(self) -> int:
        return len(BOOK_FIELDS) * self.n_bodies

    @property
    def z_start(self) -> int:
        return self.pair_start + len(PAIR_FIELDS) * self.n_pairs

    @property
    def n_binaries(self) -> int:
        return len(STORED_MODES) * self.n_books + len(IN_HAND_MODES)

    @property
    def n_vars(self) -> int:
        return self.z_start + self.n_binaries

    def modes(self, book: int) -> tuple[str, ...]:
        return IN_HAND_MODES if book == self.in_hand else STORED_MODES

    def book(self, book: int, name: str) -> int:
        """Index of a book field (``"x"``, ``"r10"``, ``"v3y"``, …)."""
        return len(BOOK_FIELDS) * book + BOOK_FIELDS.index(name)

    def pair(self, j: int, name: str) -> int:
        """Index of ``"a0"``, ``"a1"`` or ``"b"`` of pair j."""
        return self.pair_start + len(PAIR_FIELDS) * j + PAIR_FIELDS.index(name)

    def pair_of(self, left: int, right: int) -> int:
        """Pair number j of books (left, right), left < right."""
        return self.pairs.index((left, right))

    def z(self, book: int, mode: str) -> int:
        """Index of the mode binary of ``book``."""
        if book == self.in_hand:
            return self.z_start + len(STORED_MODES) * self.n_books + IN_HAND_MODES.index(mode)
        return self.z_start + len(STORED_MODES) * book + STORED_MODES.index(mode)

    @cached_property
    def z_slice(self) -> slice:
        return slice(self.z_start, self.n_vars)

    def strongest_modes(self, x: np.ndarray) -> tuple[tuple[str, ...], np.ndarray]:
        """Each body's mode with the largest z in ``x`` (ties: the first in mode order), and those
        modes as a one-hot z (``n_binaries`` entries, layout order): x's rounding when z is near
        one-hot, a decision when it is not."""
        modes, z = [], np.zeros(self.n_binaries)
        for b in range(self.n_bodies):
            idx = [self.z(b, m) for m in self.modes(b)]
            pick = int(np.argmax(x[idx]))
            modes.append(self.modes(b)[pick])
            z[idx[pick] - self.z_start] = 1.0
        return tuple(modes), z

    @cached_property
    def names(self) -> tuple[str, ...]:
        """Human-readable names of every entry of x, in order."""
        out = [f"{_book_name(b, self.in_hand)}.{f}" for b in range(self.n_bodies) for f in BOOK_FIELDS]
        out += [f"pair{j}{self.pairs[j]}.{f}" for j in range(self.n_pairs) for f in PAIR_FIELDS]
        out += [f"{_book_name(b, self.in_hand)}.z{m}" for b in range(self.n_bodies) for m in self.modes(b)]
        return tuple(out)


def _book_name(book: int, in_hand: int) -> str:
    return "h" if book == in_hand else f"b{book}"


class _Theta:
    """Named view of Θ (geometry.py layout: x, y, θ, H, W per stored book; then H_h, W_h).

    Θ may carry :func:`theta_features` after its 5N + 2 entries (symbolic builders that cannot
    evaluate a comparison, e.g. the pinned QP's polynomials, pass them as parameters of their own).
    """

    def __init__(self, theta: Any, n_books: int) -> None:
        self.t, self.n = theta, n_books

    def width(self, b: int) -> Any:
        return self.t[5 * self.n + 1] if b == self.n else self.t[5 * b + 4]

    def height(self, b: int) -> Any:
        return self.t[5 * self.n] if b == self.n else self.t[5 * b + 3]

    def centre(self, i: int) -> tuple[Any, Any]:
        return self.t[5 * i], self.t[5 * i + 1]

    def angle(self, i: int) -> Any:
        return self.t[5 * i + 2]

    def at_least_as_tall(self, b: int, other: int) -> Any:
        """1 when stored book ``b`` is at least as tall as its neighbour ``other`` (adjacent), else 0."""
        k = min(b, other)
        feature = 2 * k + (0 if b < other else 1)  # theta_features' order
        size = self.t.numel() if hasattr(self.t, "numel") else len(self.t)
        if size > 5 * self.n + 2:
            return self.t[5 * self.n + 2 + feature]
        hb, ho = self.height(b), self.height(other)
        if isinstance(hb, int | float | np.floating | np.integer):
            return float(hb >= ho)
        import casadi  # symbolic Θ: a comparison of parameters, constant within a solve

        return casadi.if_else(hb >= ho, 1.0, 0.0)


def theta_features(theta: np.ndarray, n_books: int) -> np.ndarray:
    """The comparisons the physical model's rows depend on, as 0/1: per adjacent stored pair
    (k, k + 1), [H_k ≥ H_{k+1}] and [H_{k+1} ≥ H_k] (2 (N − 1) entries)."""
    h = np.asarray(theta, dtype=float)[3 : 5 * n_books : 5]
    return np.ravel([(h[k] >= h[k + 1], h[k + 1] >= h[k]) for k in range(n_books - 1)]).astype(float)


def _cos(value: Any) -> Any:
    if isinstance(value, int | float | np.floating | np.ndarray):
        return np.cos(value)
    import casadi  # symbolic Θ: casadi is the only symbolic backend used here

    return casadi.cos(value)


def shelf_key(instance: Any) -> tuple[int, float, float]:
    """(N, shelf width, shelf height): what a model built for an instance depends on besides its
    ``ModelConfig``, so solvers key their built-once structures on it."""
    return (instance.n_books, float(instance.shelf.width), float(instance.shelf.height))


class BookshelfModel:
    """The MIBLP for N stored books and one in hand: layout, bounds, rows A–L, objective."""

    def __init__(self, n_books: int = 3, config: ModelConfig | None = None) -> None:
        self.layout = Layout(int(n_books))
        self.config = config or ModelConfig()

    @classmethod
    def for_instance(cls, instance: Any, config: ModelConfig | None = None) -> BookshelfModel:
        """The model for an instance's N and shelf, the other constants from ``config``."""
        config = replace(
            config or ModelConfig(),
            shelf_width=float(instance.shelf.width),
            shelf_height=float(instance.shelf.height),
        )
        return cls(instance.n_books, config)

    @property
    def n_books(self) -> int:
        return self.layout.n_books

    @property
    def theta_size(self) -> int:
        return 5 * self.n_books + 2

    @property
    def floor_offset(self) -> float:
        """px a resting book may hover (ModelConfig.floor_offset, else δ)."""
        c = self.config
        return c.bin_offset if c.floor_offset is None else c.floor_offset

    @property
    def n_theta_features(self) -> int:
        """How many :func:`theta_features` the rows read (0 for the paper's rows)."""
        return 2 * (self.n_books - 1) if self.config.lean_support == "contact" else 0

    def extended_theta(self, theta: np.ndarray) -> np.ndarray:
        """Θ followed by the :func:`theta_features` the rows read (Θ itself for the paper's rows)."""
        theta = np.asarray(theta, dtype=float)
        if not self.n_theta_features:
            return theta
        return np.concatenate([theta, theta_features(theta, self.n_books)])

    # ---- constants ----
    @property
    def big_m_length(self) -> float:
        """M for rows in px: the constant M, or the largest |expr| the bounds allow."""
        c = self.config
        if c.big_m_rule == "constant":
            return c.big_m
        # |a·v − b| ≤ (|v.x| + |v.y|) + |b| ≤ 2 (W_s/2 + H_s) bounds every length row.
        return c.shelf_width + 2 * c.shelf_height

    @property
    def big_m_sine(self) -> float:
        """M for rows on r10 ∈ [−1, 1]."""
        return self.config.big_m if self.config.big_m_rule == "constant" else 2.0

    @property
    def b_bound(self) -> float:
        """|b_j| ≤ W_s/2 + H_s: a line through the shelf with |a_d| ≤ 1."""
        return self.config.shelf_width / 2 + self.config.shelf_height

    # ---- bounds: the box of every variable; B and D are exactly bounds ----
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lb, ub) of x. Vertex boxes are family B and r00 ≥ 0 is family D."""
        lay, c = self.layout, self.config
        lb, ub = np.full(lay.n_vars, -1.0), np.full(lay.n_vars, 1.0)
        for b in range(lay.n_bodies):
            for f in BOOK_FIELDS:
                i = lay.book(b, f)
                if f.endswith("x"):
                    lb[i], ub[i] = c.left, c.right
                elif f.endswith("y"):
                    lb[i], ub[i] = 0.0, c.shelf_height
            lb[lay.book(b, "r00")] = c.solver_margin
        for j in range(lay.n_pairs):
            lb[lay.pair(j, "b")], ub[lay.pair(j, "b")] = -self.b_bound, self.b_bound
        lb[lay.z_slice] = 0.0
        return lb, ub

    # ---- rows ----
    def rows(self, x: Any, theta: Any, families: Sequence[str] = FAMILIES) -> list[Row]:
        """Rows of the named families at (x, Θ); numpy or casadi."""
        out: list[Row] = []
        th = _Theta(theta, self.n_books)
        for name in families:
            if name not in FAMILY_ROWS:
                raise ValueError(f"unknown constraint family {name!r}; known: {FAMILIES}")
            out.extend(FAMILY_ROWS[name](self, x, th))
        return out

    def objective(self, x: Any, theta: Any) -> Any:
        """f(x; Θ) of formulation.md §4 (px², constant dropped)."""
        lay, th = self.layout, _Theta(theta, self.n_books)
        f = 0.0
        for i in range(self.n_books):
            cx, cy = th.centre(i)
            px, py, c = x[lay.book(i, "x")], x[lay.book(i, "y")], x[lay.book(i, "r00")]
            f = f + px * px - 2 * cx * px + py * py - 2 * cy * py + c * c - 2 * _cos(th.angle(i)) * c
        return f

    def objective_constant(self, theta: np.ndarray) -> float:
        """K(Θ): f + K is the true squared displacement."""
        th = _Theta(np.asarray(theta, dtype=float), self.n_books)
        return float(
            sum(th.centre(i)[0] ** 2 + th.centre(i)[1] ** 2 + np.cos(th.angle(i)) ** 2
                for i in range(self.n_books))
        )  # fmt: skip

    # ---- numeric views ----
    def check_x(self, x: np.ndarray) -> np.ndarray:
        """x as a float vector of this model's layout; ValueError on a wrong shape, NaN or inf."""
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(
                f"x must be a vector of {self.layout.n_vars} numbers, got {type(x).__name__}: {e}"
            ) from None
        if x.shape != (self.layout.n_vars,):
            raise ValueError(
                f"x must have shape ({self.layout.n_vars},) for N = {self.n_books}, got {x.shape}"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("x contains NaN or inf")
        return x

    def _check_theta(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.theta_size,):
            raise ValueError(
                f"Θ must have shape ({self.theta_size},) for N = {self.n_books}, got {theta.shape}"
            )
        if not np.all(np.isfinite(theta)):
            raise ValueError("Θ contains NaN or inf")
        return theta

    def binaries(self, x: np.ndarray) -> np.ndarray:
        """z rounded to {0, 1} (int8), in layout order."""
        return np.rint(np.clip(self.check_x(x)[self.layout.z_slice], 0, 1)).astype(np.int8)

    def placement(self, x: np.ndarray) -> np.ndarray:
        """(N+1, 3) rows x, y, θ = atan2(r10, r00): stored books in order, then the in-hand book."""
        x, lay = self.check_x(x), self.layout
        return np.array(
            [(x[lay.book(b, "x")], x[lay.book(b, "y")],
              np.arctan2(x[lay.book(b, "r10")], x[lay.book(b, "r00")])) for b in range(lay.n_bodies)]
        )  # fmt: skip

    def max_violation(
        self, x: np.ndarray, theta: np.ndarray, round_binaries: bool = True
    ) -> dict[str, float]:
        """Largest violation of each exact family A–L at a numeric x (0 when satisfied).

        With ``round_binaries`` the mode binaries are rounded to {0, 1} first, so the rows are
        exactly the MIBLP's for that mode assignment, and ``"integrality"`` reports how far the
        given z was from binary. Without it, z is used as given and G includes that distance.
        """
        x, theta, integrality = self._violation_point(x, theta, round_binaries)
        out = dict.fromkeys(FAMILIES, 0.0)
        for row in self.rows(x, theta):
            value = float(row.expr)
            out[row.family] = max(out[row.family], row.lb - value, value - row.ub)
        return self._with_bounds(out, x, integrality, round_binaries)

    def _violation_point(
        self, x: np.ndarray, theta: np.ndarray, round_binaries: bool
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(x with z rounded if asked, Θ checked, how far z was from binary): where rows are evaluated."""
        x, theta = self.check_x(x).copy(), self._check_theta(theta)
        zs = self.layout.z_slice
        integrality = float(np.max(np.minimum(np.abs(x[zs]), np.abs(1 - x[zs]))))
        if round_binaries:
            x[zs] = np.rint(np.clip(x[zs], 0, 1))
        return x, theta, integrality

    def _with_bounds(
        self, out: dict[str, float], x: np.ndarray, integrality: float, round_binaries: bool
    ) -> dict[str, float]:
        """Add the bound families B and D (other boxes are not in A–L) and the integrality entry."""
        lb, ub = self._bounds
        box = np.maximum(lb - x, x - ub)
        for name, idx in self._bound_index.items():
            out[name] = max(out[name], float(box[idx].max(initial=0.0)))
        if round_binaries:
            out["integrality"] = integrality
        else:
            out["G"] = max(out["G"], integrality)
        return out

    @cached_property
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.bounds()

    @cached_property
    def _bound_index(self) -> dict[str, np.ndarray]:
        return {name: self._bound_indices(name) for name in ("B", "D")}

    @cached_property
    def residuals(self) -> Residuals:
        """:meth:`max_violation` from casadi functions built once (for solvers that call it per solve)."""
        return Residuals(self)

    def _bound_indices(self, family: str) -> np.ndarray:
        lay = self.layout
        if family == "D":
            return np.array([lay.book(b, "r00") for b in range(lay.n_bodies)])
        return np.array(
            [lay.book(b, f) for b in range(lay.n_bodies) for f in BOOK_FIELDS if f.startswith("v")]
        )


class Residuals:
    """The exact rows A–L of a model as one casadi function of (x, Θ), built once.

    ``residuals(x, theta)`` returns what ``model.max_violation(x, theta)`` returns (same keys, the
    same values up to floating-point rounding of the row expressions) without rebuilding the rows
    in Python on every call: about 0.05 ms instead of about 1 ms for N = 3.
    """

    def __init__(self, model: BookshelfModel) -> None:
        import casadi as ca

        self.model = model
        lay = model.layout
        x = ca.SX.sym("x", lay.n_vars)
        p = ca.SX.sym("theta", model.theta_size)
        rows = model.rows(x, p)
        self.function = ca.Function("residuals", [x, p], [ca.vertcat(*[r.expr for r in rows])])
        self.lb = np.array([r.lb for r in rows], dtype=float)
        self.ub = np.array([r.ub for r in rows], dtype=float)
        fam = [r.family for r in rows]
        self.families = [f for f in FAMILIES if f in fam]
        # rows come family by family (model.rows extends per family): contiguous slices
        self.starts = np.array([fam.index(f) for f in self.families])

    def __call__(self, x: np.ndarray, theta: np.ndarray, round_binaries: bool = True) -> dict[str, float]:
        x, theta, integrality = self.model._violation_point(x, theta, round_binaries)
        values = np.asarray(self.function(x, theta), dtype=float).ravel()
        worst = np.maximum(np.maximum(self.lb - values, values - self.ub), 0.0)
        per_family = np.maximum.reduceat(worst, self.starts)
        out = dict.fromkeys(FAMILIES, 0.0)
        out.update({f: float(v) for f, v in zip(self.families, per_family, strict=True)})
        return self.model._with_bounds(out, x, integrality, round_binaries)


# ---- helpers shared by the families ----
def _vertex(model: BookshelfModel, x: Any, b: int, k: int) -> tuple[Any, Any]:
    lay = model.layout
    return x[lay.book(b, f"v{k}x")], x[lay.book(b, f"v{k}y")]


def _gate(model: BookshelfModel, *literals: tuple[int, str, int]) -> tuple[tuple[int, int], ...]:
    """Row.gate of (book, mode, required value) literals."""
    return tuple((model.layout.z(b, m), req) for b, m, req in literals)


def _slack(x: Any, gate: tuple[tuple[int, int], ...], big: float) -> Any:
    """M per unmet literal: 0 when every literal of the gate holds (1 − z for z = 1, z for z = 0)."""
    total = 0.0
    for k, req in gate:
        total = total + ((1 - x[k]) if req else x[k])
    return big * total


def _relaxed(
    family: str,
    label: str,
    expr: Any,
    lb: float,
    ub: float,
    x: Any,
    gate: tuple[tuple[int, int], ...],
    big: float,
    bilinear: bool = False,
) -> list[Row]:
    """``lb ≤ expr ≤ ub`` when the gate's literals hold, vacuous otherwise: one row per finite side."""
    slack = _slack(x, gate, big)
    rows = []
    if lb > -INF:
        rows.append(Row(family, f"{label}>=", expr + slack, lb, INF, bilinear, gate))
    if ub < INF:
        rows.append(Row(family, f"{label}<=", expr - slack, -INF, ub, bilinear, gate))
    return rows


def _sep(model: BookshelfModel, x: Any, j: int, v: tuple[Any, Any]) -> Any:
    """a_jᵀv − b_j."""
    lay = model.layout
    return x[lay.pair(j, "a0")] * v[0] + x[lay.pair(j, "a1")] * v[1] - x[lay.pair(j, "b")]


# ---- A: vertices are the rotated corners, v_k = p + R h_k ----
def rows_a(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    lay, rows = model.layout, []
    for b in range(lay.n_bodies):
        w, eta = th.width(b) / 2, th.height(b) / 2
        px, py = x[lay.book(b, "x")], x[lay.book(b, "y")]
        r00, r01, r10, r11 = (x[lay.book(b, f)] for f in ("r00", "r01", "r10", "r11"))
        for k, (sx, sy) in enumerate(CORNER_SIGNS, start=1):
            hx, hy = sx * w, sy * eta
            vx, vy = _vertex(model, x, b, k)
            rows.append(Row("A", f"A:b{b}.v{k}x", vx - px - r00 * hx - r01 * hy, 0.0, 0.0))
            rows.append(Row("A", f"A:b{b}.v{k}y", vy - py - r10 * hx - r11 * hy, 0.0, 0.0))
    return rows


# ---- B: every vertex inside the shelf interior (no tolerance) ----
def rows_b(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    c, rows = model.config, []
    for b in range(model.layout.n_bodies):
        for k in range(1, 5):
            vx, vy = _vertex(model, x, b, k)
            rows.append(Row("B", f"B:b{b}.v{k}x", vx, c.left, c.right))
            rows.append(Row("B", f"B:b{b}.v{k}y", vy, 0.0, c.shelf_height))
    return rows


# ---- C: R is a rotation: linear ties and cos² + sin² = 1 ----
def rows_c(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    lay, rows = model.layout, []
    for b in range(lay.n_bodies):
        r00, r01, r10, r11 = (x[lay.book(b, f)] for f in ("r00", "r01", "r10", "r11"))
        rows.append(Row("C", f"C:b{b}.r11=r00", r11 - r00, 0.0, 0.0))
        rows.append(Row("C", f"C:b{b}.r01=-r10", r01 + r10, 0.0, 0.0))
        rows.append(Row("C", f"C:b{b}.unit", r00 * r00 + r10 * r10, 1.0, 1.0, True))
    return rows


# ---- D: right side up, θ ∈ [−π/2, π/2] ----
def rows_d(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    lay = model.layout
    return [Row("D", f"D:b{b}.r00>=0", x[lay.book(b, "r00")], 0.0, INF) for b in range(lay.n_bodies)]


# ---- E: a_j separates pair j, left member on the ≤ side ----
def rows_e(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    rows = []
    for j, (left, right) in enumerate(model.layout.pairs):
        for k in range(1, 5):
            rows.append(
                Row("E", f"E:j{j}.l.v{k}", _sep(model, x, j, _vertex(model, x, left, k)), -INF, 0.0, True)
            )
            rows.append(
                Row("E", f"E:j{j}.r.v{k}", _sep(model, x, j, _vertex(model, x, right, k)), 0.0, INF, True)
            )
    return rows


# ---- F: separating normals have unit length ----
def rows_f(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    lay = model.layout
    return [
        Row("F", f"F:j{j}.unit", x[lay.pair(j, "a0")] ** 2 + x[lay.pair(j, "a1")] ** 2, 1.0, 1.0, True)
        for j in range(lay.n_pairs)
    ]


# ---- G: exactly one mode per book (integrality is z's domain, not a row) ----
def rows_g(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    lay, rows = model.layout, []
    for b in range(lay.n_bodies):
        total = 0.0
        for m in lay.modes(b):
            total = total + x[lay.z(b, m)]
        rows.append(Row("G", f"G:b{b}.sum", total, 1.0, 1.0))
    return rows


def _floor_rest(model: BookshelfModel, x: Any, th: _Theta, family: str, mode: str, lying: bool) -> list[Row]:
    """Centre height at W/2 (lying) or H/2 (upright), ± δ, when the mode is on."""
    c, rows = model.config, []
    d = model.floor_offset
    top = d - c.solver_margin
    for b in range(model.layout.n_bodies):
        half = th.width(b) / 2 if lying else th.height(b) / 2
        gate = _gate(model, (b, mode, 1))
        y = x[model.layout.book(b, "y")]
        rows += _relaxed(family, f"{family}1:b{b}.y", y - half, -d, top, x, gate, model.big_m_length)
    return rows


def _sine_rows(model: BookshelfModel, x: Any, family: str, mode: str, lb: float, ub: float) -> list[Row]:
    """lb ≤ sin θ = r10 ≤ ub for every book in ``mode``."""
    rows = []
    for b in range(model.layout.n_bodies):
        r10 = x[model.layout.book(b, "r10")]
        rows += _relaxed(
            family, f"{family}1:b{b}.r10", r10, lb, ub, x, _gate(model, (b, mode, 1)), model.big_m_sine
        )
    return rows


# ---- H: lying on its right side, sin θ ≤ −1 + ε_θ, centre at W/2 ----
def rows_h(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    eps = model.config.angle_offset
    return _sine_rows(model, x, "H", "LR", -INF, -1 + eps) + _floor_rest(model, x, th, "H", "LR", lying=True)


# ---- I: upright, |sin θ| ≤ ε_θ, centre at H/2 ----
def rows_i(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    eps = model.config.angle_offset
    return _sine_rows(model, x, "I", "UP", -eps, eps) + _floor_rest(model, x, th, "I", "UP", lying=False)


# ---- J: lying on its left side, sin θ ≥ 1 − ε_θ, centre at W/2 ----
def rows_j(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    eps = model.config.angle_offset
    return _sine_rows(model, x, "J", "LL", 1 - eps, INF) + _floor_rest(model, x, th, "J", "LL", lying=True)


class _Lean(NamedTuple):
    """One side's lean geometry: K (left) or L (right), mirrored vertex labels (formulation.md §1)."""

    family: str
    mode: str  # the stored mode, KL / KR
    pivot: int  # the floor corner it turns on: v3 (K) / v2 (L)
    top: int  # the top corner on the lean side: v4 (K) / v1 (L)
    far: int  # the corner opposite the pivot: v1 (K) / v4 (L); the centre is (pivot + far) / 2
    nb_corner: dict[str, int]  # the neighbour's top corner toward the leaning book, per its mode
    nb_face: int  # a standing neighbour's floor corner on the face toward the leaning book: v2 (K) / v3 (L)
    paper_corner: int  # the neighbour's corner the paper's K1 / L1 put on the line: v1 (K) / v4 (L)


# a left neighbour's top-right corner: v1 upright or leaning, v2 lying left, v4 lying right; a
# right neighbour's top-left corner: v4, v1, v3 (rotate the body-frame signs of CORNER_SIGNS by ±π/2)
_K = _Lean("K", "KL", 3, 4, 1, {"UP": 1, "KL": 1, "KR": 1, "LL": 2, "LR": 4}, 2, 1)
_L = _Lean("L", "KR", 2, 1, 4, {"UP": 4, "KL": 4, "KR": 4, "LL": 1, "LR": 3}, 3, 4)
_LYING = ("LL", "LR")
_STANDING = ("UP", "KL", "KR")


def _lean_rows(model: BookshelfModel, x: Any, th: _Theta, side: _Lean) -> list[Row]:
    """Rows K (lean left) or L (lean right) of every stored book, paper's or physical (ModelConfig)."""
    lay, c, rows = model.layout, model.config, []
    d, big, f = c.bin_offset, model.big_m_length, side.family
    left = f == "K"
    wall_book = 0 if left else model.n_books - 1
    for i in range(model.n_books):
        on = (i, side.mode, 1)
        gate = _gate(model, on)
        xi = x[lay.book(i, "x")]
        pivot, top, far = (_vertex(model, x, i, k) for k in (side.pivot, side.top, side.far))
        # how far the centre sits past the pivot toward the lean (the lever of gravity), px
        lever = (pivot[0] - far[0]) / 2 if left else (far[0] - pivot[0]) / 2
        if i == wall_book:
            # K1 / L1 wall: the top corner against the wall (paper: K1 in a window t_w wide)
            if left:
                high = c.left + d + (c.wall_thickness if c.wall_lean == "paper" else 0.0)
                rows += _relaxed(f, f"{f}1:b{i}.wall", top[0], c.left - d, high, x, gate, big)
            else:
                thick = c.wall_thickness if c.right_wall == "symmetric" and c.wall_lean == "paper" else 0.0
                rows += _relaxed(f, f"{f}1:b{i}.wall", top[0], c.right - d - thick, c.right + d, x, gate, big)
            if c.lean_com_margin is not None:
                rows += _relaxed(f, f"{f}2:b{i}.wall.lever", lever, c.lean_com_margin, INF, x, gate, big)
            if c.lean_friction is not None:
                # the wall pushes horizontally at the top corner: N (top_y − pivot_y) = m g a, N ≤ μ m g
                mu = c.lean_friction
                rows += _relaxed(
                    f, f"{f}4:b{i}.wall", lever - mu * (top[1] - pivot[1]), -INF, 0.0, x, gate, big
                )
        else:
            nb = i - 1 if left else i + 1
            j = lay.pair_of(nb, i) if left else lay.pair_of(i, nb)
            rows += _lean_support(model, x, th, side, _LeanOn(i, nb, j, gate, pivot, top, lever))
            if not c.lean_chains:
                # K5 / L5: 1 ≤ 0 when both lean the same way (M per unmet literal otherwise)
                chain = gate + _gate(model, (nb, side.mode, 1))
                rows += _relaxed(f, f"{f}5:b{i}.no_chain", 1.0, -INF, 0.0, x, chain, big)
            # K2 / L2: the centre on the leaning side of the neighbour's, and past its own pivot
            x_nb = x[lay.book(nb, "x")]
            margin = 0.0 if c.lean_com_margin is None else c.lean_com_margin
            if left:
                rows += _relaxed(f, f"K2:b{i}.x>=nb", xi - x_nb, 0.0, INF, x, gate, big)
                rows += _relaxed(f, f"K2:b{i}.x<=v3", pivot[0] - xi, margin, INF, x, gate, big)
            else:
                rows += _relaxed(f, f"L2:b{i}.x>=v2", xi - pivot[0], margin, INF, x, gate, big)
                rows += _relaxed(f, f"L2:b{i}.x<=nb", x_nb - xi, 0.0, INF, x, gate, big)
        # K3 / L3: the pivot on the floor, the top tilted toward the lean
        floor = model.floor_offset
        rows += _relaxed(f, f"{f}3:b{i}.floor", pivot[1], -floor, floor - c.solver_margin, x, gate, big)
        r10 = x[lay.book(i, "r10")]
        rows += _relaxed(f, f"{f}3:b{i}.{'r10>=0' if left else 'r10<=0'}", r10,
                         0.0 if left else -INF, INF if left else 0.0, x, gate, model.big_m_sine)  # fmt: skip
    return rows


class _LeanOn(NamedTuple):
    """Stored book ``i`` leaning on neighbour ``nb`` across pair ``j``'s line, under ``gate``."""

    i: int
    nb: int
    j: int
    gate: tuple[tuple[int, int], ...]
    pivot: tuple[Any, Any]  # its floor corner
    top: tuple[Any, Any]  # its top corner on the lean side
    lever: Any  # px its centre sits past the pivot


def _lean_support(model: BookshelfModel, x: Any, th: _Theta, side: _Lean, on: _LeanOn) -> list[Row]:
    """K1 / L1 (the lean's contact on neighbour ``nb`` through pair j's line) and K4 / L4 (its friction)."""
    c, f, big, rows = model.config, side.family, model.big_m_length, []
    i, nb, j, gate, pivot, top, lever = on
    own = _relaxed(f, f"{f}1:b{i}.own.v{side.top}", _sep(model, x, j, top), 0.0, 0.0, x, gate, big, True)
    # per case: (gate, name, the neighbour's corner on the line, whether that corner must lie below
    # the top corner, the heights the contact may be at for the friction rows)
    if c.lean_support == "paper":
        corner = _vertex(model, x, nb, side.paper_corner)
        # the contact is the neighbour's corner or the top corner: friction with the lower of both
        cases = [(gate, f"v{side.paper_corner}", corner, False, (corner[1], top[1]))]
    else:
        standing = gate + _gate(model, *((nb, m, 0) for m in _LYING))
        corner = _vertex(model, x, nb, side.nb_corner["UP"])
        cases = [(standing, f"v{side.nb_corner['UP']}", corner, False, ())]  # the rest: _standing_support
        rows += _standing_support(model, x, th, side, on._replace(gate=standing), corner)
        for m in _LYING:
            corner = _vertex(model, x, nb, side.nb_corner[m])
            name = f"{m}.v{side.nb_corner[m]}"
            cases.append((gate + _gate(model, (nb, m, 1)), name, corner, True, (corner[1],)))
        # on a lying neighbour the line is the leaning book's own face: its pivot on the line too
        lying = gate + _gate(model, *((nb, m, 0) for m in _STANDING))
        rows += _relaxed(
            f, f"{f}1:b{i}.own.v{side.pivot}", _sep(model, x, j, pivot), 0.0, 0.0, x, lying, big, True
        )
    for k, (case_gate, name, corner, below, heights) in enumerate(cases):
        nb_rows = _relaxed(
            f, f"{f}1:b{i}.nb.{name}", _sep(model, x, j, corner), 0.0, 0.0, x, case_gate, big, True
        )
        if k == 0:  # the paper's order: the left book's corner first (K: the neighbour's, L: its own)
            nb_rows = nb_rows + own if f == "K" else own + nb_rows
        rows += nb_rows
        if below:
            # the supporting corner is on the face, not above the leaning book's top corner
            rows += _relaxed(
                f, f"{f}1:b{i}.nb.{name}.below", corner[1] - top[1], -INF, 0.0, x, case_gate, big
            )
        for h, height in enumerate(heights):
            rows += _friction(model, x, f"{f}4:b{i}.{name}.{h}", j, lever, height - pivot[1], case_gate)
    return rows


def _friction(
    model: BookshelfModel, x: Any, label: str, j: int, lever: Any, rise: Any, gate: tuple, extra: Any = 0.0
) -> list[Row]:
    """K4 / L4: the floor holds the pivot. Torque balance about the pivot gives the contact force
    N = m g a / ℓ, and |F_x| ≤ μ F_y at the floor is a (n_x + μ n_y) ≤ μ ℓ (n = ±a_j into the book,
    a the lever); conservatively a (n_x + μ) ≤ μ · rise (n_y ≤ 1, ℓ ≥ the contact's rise above the
    pivot). ``extra`` adds to the slack (a Θ-selected contact type)."""
    mu = model.config.lean_friction
    if mu is None:
        return []
    a0 = x[model.layout.pair(j, "a0")]
    expr = lever * a0 + mu * lever - mu * rise - model.big_m_length * extra
    return _relaxed(label[0], label, expr, -INF, 0.0, x, gate, model.big_m_length, True)


def _standing_support(
    model: BookshelfModel, x: Any, th: _Theta, side: _Lean, on: _LeanOn, corner: tuple[Any, Any]
) -> list[Row]:
    """A lean on a standing neighbour (UP, KL, KR): the lower of the two top corners rests on the
    other book's face. Which one is chosen by Θ: on a neighbour at least as tall, the leaning book's
    top corner lies on the neighbour's face (the line through its two face corners) below its top
    corner; on a shorter one, the neighbour's top corner lies on the leaning face (the line through
    the pivot) below the leaning book's top corner."""
    f, big, rows = side.family, model.big_m_length, []
    i, nb, j, gate, pivot, top, lever = on
    taller = th.at_least_as_tall(nb, i)  # 1: the neighbour's face carries the contact
    face = _vertex(model, x, nb, side.nb_face)
    # slack for the other case: M when the case is not Θ's (a Θ constant, not a mode literal)
    for case, own_face in (("taller", False), ("shorter", True)):
        off = (1 - taller) if own_face is False else taller
        base = f"{f}1:b{i}.nb.{case}"
        line = _sep(model, x, j, pivot if own_face else face)
        low = top[1] - corner[1] if not own_face else corner[1] - top[1]
        rise = (top[1] if not own_face else corner[1]) - pivot[1]
        rows += _relaxed(f, f"{base}.line", line + big * off, 0.0, INF, x, gate, big, True)
        rows += _relaxed(f, f"{base}.line", line - big * off, -INF, 0.0, x, gate, big, True)
        rows += _relaxed(f, f"{base}.below", low - big * off, -INF, 0.0, x, gate, big)
        rows += _friction(model, x, f"{f}4:b{i}.{case}", j, lever, rise, gate, off)
    return rows


# ---- K: stored book leaning left on its left neighbour (or the left wall) ----
def rows_k(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    return _lean_rows(model, x, th, _K)


# ---- L: stored book leaning right on its right neighbour (or the right wall) ----
def rows_l(model: BookshelfModel, x: Any, th: _Theta) -> list[Row]:
    return _lean_rows(model, x, th, _L)


FAMILY_ROWS: dict[str, Callable[[BookshelfModel, Any, _Theta], list[Row]]] = {
    "A": rows_a, "B": rows_b, "C": rows_c, "D": rows_d, "E": rows_e, "F": rows_f,
    "G": rows_g, "H": rows_h, "I": rows_i, "J": rows_j, "K": rows_k, "L": rows_l,
}  # fmt: skip
