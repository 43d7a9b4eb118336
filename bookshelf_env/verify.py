"""The one judge of success: exact geometry plus a pymunk stability test.

A placement is an (N+1, 3) array of poses (x, y, θ): the N stored books in index order, then the
book in hand. It succeeds when it is

- feasible: no two books overlap, every vertex is inside the shelf, every book touches the floor
  and stands right side up (cos θ ≥ 0, the model's constraint D), all within ``Tolerances``; and
- stable: left alone in a fresh pymunk world for ``settle_time`` s, no book moves or turns by more
  than the tolerances, and every book still touches the floor.

Solvers never decide success; their own claim is reported beside this verdict.

Each env version fixes its tolerances (``TOLERANCE_PRESETS``): ``BookPlace-v0`` judges with
``Tolerances()``, ``BookPlace-v1`` with ``Tolerances.v1()``, which settles the v0 check's two ties
with the model's own tolerances (BENCHMARKS.md, "The verifier's ties (issue 14)"): a book within
ε_θ of upright or lying may also move by what falling flat takes, δ + tilt·√(W² + H²)/2 + 1 px,
and a lowest vertex may sit 1e-3 px above δ (the MPCC puts optimal points at δ + 2e-4).

Two shortcuts, with vectorised geometry and a tight step loop, make ``verify`` two to three times
faster without changing any ``success`` (measured against the full run by
``python benchmarks/run.py verify``, tested in ``tests/test_fast_verify.py``):

- When the exact geometry already fails, the stability test is skipped (``physics="if_feasible"``,
  the default): such a placement fails whatever physics does. Its verdict then has ``stable=False``,
  ``stability=None`` and only geometric violations; ``physics="always"`` runs the test anyway and
  reports the physics violations too, as ``verify`` did before.
- The stability test ends early once the scene is at rest and no book is near a limit
  (``Tolerances.early_stop``, see ``physics.RestStop``); the motion it reports then is that of the
  moment it stopped, within a few hundredths of a px of the full run's (at most 0.018 measured).

Issue 29 then made each call about 0.55× as long at the median (0.76× at p90) without changing any
verdict, bit for bit (``PYTHONPATH=. python benchmarks/run.py verify --before`` against the code
before it, kept in ``tests/reference_verify.py``; tested in ``tests/test_verify_speed.py``): the
stability test's world is built with chipmunk's C API instead of pymunk's Python objects
(``physics._Scene``: the same C calls, a fresh world per check), floor contact is read by the same C
collision test without pymunk's query callbacks, and the per-frame rest test, the geometry and the
bookkeeping make fewer numpy calls with the same arithmetic.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from bookshelf_env.geometry import vertices, wrap_angle
from bookshelf_env.instance import Instance
from bookshelf_env.physics import PhysicsConfig, RestStop, StabilityReport, stability_report

# Beyond this distance from the shelf a pose is not simulated: it is plainly infeasible, and
# huge coordinates only make the physics meaningless.
_SIMULATION_LIMIT_PX = 1e4

_NEXT_VERTEX = np.array([1, 2, 3, 0])
_TO_NORMAL = np.array([-1.0, 1.0])  # an edge (e_x, e_y) reversed and times this is its normal

PhysicsMode = Literal["if_feasible", "always"]
_PHYSICS_MODES = ("if_feasible", "always")


@dataclass(frozen=True)
class Tolerances:
    """How exact "exact" is. Defaults are measured (BENCHMARKS.md, "Verifier tolerances").

    The corner rounding of the physics shapes (1 px, cut into the rectangle) lets a settled
    leaning book's nominal corner sit up to 0.41 px inside a neighbour or below the floor, and
    pymunk lets contacts sink by its collision slop (0.1 px): 1 px covers both, a 3 px overlap does
    not pass. Floor contact uses the model's δ = 1.5 px.

    The motion limits accept what the model itself calls feasible and physics merely settles: a
    book hovering δ = 1.5 px drops 1.5 px, and an "upright" book tilted by ε_θ = 0.05 rad falls
    flat, turning 0.05 rad and moving its centre up to about H/2·ε_θ ≈ 2.3 px. On MPCC solutions
    such settling measured ≤ 2.6 px and ≤ 0.062 rad, while every book that slid or tipped moved
    ≥ 4.5 px and turned ≥ 0.13 rad; 3 px and 0.1 rad sit in that gap.
    """

    overlap_px: float = 1.0  # largest allowed penetration depth between two books
    outside_px: float = 1.0  # how far a vertex may lie outside the shelf
    floor_gap_px: float = 1.5  # a book's lowest vertex may be this far above the floor
    upright_cos: float = -1e-9  # cos θ must be at least this (θ within [-π/2, π/2])
    max_displacement_px: float = 3.0  # centre motion allowed during the stability test
    max_rotation_rad: float = 0.1  # rotation allowed during the stability test
    settle_time: float = 1.0  # s simulated in the stability test
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    # End the stability test once the scene is at rest away from every limit (physics.RestStop);
    # False simulates all of settle_time (the reference the early stop is tested against).
    early_stop: bool = True
    # The settling allowance (BookPlace-v1; None: off, as in v0). A book whose tilt from upright or
    # lying has sin ≤ flat_sin may move its centre by max(max_displacement_px, floor_gap_px +
    # tilt·√(W² + H²)/2 + settling_margin_px): a drop of δ, then falling flat about its lowest corner.
    # The margin covers the rounded corners, pymunk's slop and a slide on landing: 1 px is the
    # smallest robust one measured (0.72 px needed; from 2 px two 5.4–5.6 px slides would pass).
    # Leaning books keep the limit.
    flat_sin: float | None = None
    settling_margin_px: float = 1.0

    def __post_init__(self) -> None:
        if self.flat_sin is not None and not (np.isfinite(self.flat_sin) and 0 <= self.flat_sin < 1):
            raise ValueError(f"Tolerances.flat_sin must be None or in [0, 1), got {self.flat_sin!r}")
        for name in (
            "overlap_px",
            "outside_px",
            "floor_gap_px",
            "max_displacement_px",
            "max_rotation_rad",
            "settle_time",
            "settling_margin_px",
        ):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"Tolerances.{name} must be >= 0 and finite, got {value!r}")
        if self.settle_time > 60.0:  # s simulated per verify; more only makes a call take minutes
            raise ValueError(f"Tolerances.settle_time must be at most 60 s, got {self.settle_time!r}")
        if not -1.0 <= self.upright_cos <= 1.0:
            raise ValueError(f"Tolerances.upright_cos must be in [-1, 1], got {self.upright_cos!r}")
        if not isinstance(self.early_stop, bool):
            raise ValueError(f"Tolerances.early_stop must be True or False, got {self.early_stop!r}")

    @classmethod
    def v1(cls) -> Tolerances:
        """BookPlace-v1's tolerances: v0's, with the settling allowance for books within ε_θ = 0.05
        (plus 1e-3 of solver tolerance) of flat and a floor gap of δ + 1e-3 px."""
        return cls(floor_gap_px=1.5 + 1e-3, flat_sin=0.05 + 1e-3)

    @classmethod
    def preset(cls, name: str) -> Tolerances:
        """The tolerances of an env version by name: ``"v0"`` or ``"v1"``."""
        if name not in TOLERANCE_PRESETS:
            raise ValueError(f"unknown tolerance preset {name!r}; known: {sorted(TOLERANCE_PRESETS)}")
        return TOLERANCE_PRESETS[name]

    def displacement_limits(self, sizes: np.ndarray, placement: np.ndarray) -> np.ndarray | None:
        """(B,) each book's centre-motion limit, px, or None when every book has max_displacement_px."""
        if self.flat_sin is None:
            return None
        sizes = np.asarray(sizes, dtype=float)
        angle = np.abs(wrap_angle(np.asarray(placement, dtype=float)[:, 2]))  # [0, π/2]
        tilt = np.minimum(angle, np.pi / 2 - angle)  # from upright or lying
        fall = np.hypot(sizes[:, 0], sizes[:, 1]) / 2 * tilt
        allowance = self.floor_gap_px + fall + self.settling_margin_px
        return np.where(
            np.sin(tilt) <= self.flat_sin,
            np.maximum(self.max_displacement_px, allowance),
            self.max_displacement_px,
        )


TOLERANCE_PRESETS: dict[str, Tolerances] = {"v0": Tolerances(), "v1": Tolerances.v1()}
_DEFAULT_TOLERANCES = TOLERANCE_PRESETS["v0"]  # Tolerances() is frozen: made once, not per call


@dataclass(frozen=True)
class Violation:
    """One broken rule: ``kind`` names it, ``books`` are the indices, ``amount`` says how badly.

    Kinds: ``overlap`` (penetration depth, px, for a pair), ``outside_shelf`` (px beyond the
    shelf), ``not_on_floor`` (px above the floor), ``upside_down`` (cos θ), ``moved_by_physics``
    (px of centre motion), ``turned_by_physics`` (rad), ``fell_off_floor`` (lost floor contact in
    the stability test; amount 1). Books are numbered 0..N-1 stored, N the book in hand.
    """

    kind: str
    books: tuple[int, ...]
    amount: float

    def __str__(self) -> str:
        return f"{self.kind}{list(self.books)}={self.amount:.3g}"


@dataclass(frozen=True)
class Verdict:
    """The verdict on one placement."""

    success: bool  # feasible and stable
    feasible: bool  # exact geometry within tolerances
    stable: bool  # the stability test passed (False if it was not run)
    objective: float  # the paper's f, constant dropped (formulation.md §4), px²; inf if overflowed
    cost: float  # true squared displacement of the stored books' centres, px²; inf if overflowed
    violations: tuple[Violation, ...]  # geometry first, then physics (if the test ran)
    # None when the stability test did not run: the placement was too far off to simulate, or its
    # geometry failed and verify ran with physics="if_feasible" (the default).
    stability: StabilityReport | None

    def kinds(self) -> set[str]:
        """The kinds of violation present."""
        return {v.kind for v in self.violations}


def check_placement(instance: Instance, placement: np.ndarray) -> np.ndarray:
    """Validate a placement's shape and values; return it as float64 (N+1, 3).

    Raises:
        ValueError: wrong shape, a NaN or infinite entry, or a masked array with masked entries.
    """
    if np.ma.is_masked(placement):  # np.asarray would drop the mask and judge the hidden numbers
        raise ValueError("a placement must be plain numbers; this masked array has masked entries")
    try:
        arr = np.asarray(placement, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"a placement must be an (N+1, 3) array of numbers: {e}") from e
    expected = (instance.n_books + 1, 3)
    if arr.shape != expected:
        raise ValueError(
            f"a placement must have shape {expected} (rows: {instance.n_books} stored books, then "
            f"the in-hand book; columns x px, y px, θ rad), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr)).tolist()
        raise ValueError(f"a placement must be finite; non-finite entries at (row, col) {bad}")
    return arr


def objective(instance: Instance, placement: np.ndarray) -> float:
    """The paper's f: Σ_i x_i² - 2 c_x x_i + y_i² - 2 c_y y_i + cos²θ_i - 2 cos θ0_i cos θ_i."""
    stored = np.asarray(placement, dtype=float)[: instance.n_books]
    target = instance.stored_poses
    pos = (stored[:, :2] ** 2 - 2 * target[:, :2] * stored[:, :2]).sum()
    c = np.cos(stored[:, 2])
    return float(pos + (c**2 - 2 * np.cos(target[:, 2]) * c).sum())


def displacement_cost(instance: Instance, placement: np.ndarray) -> float:
    """Σ_i ||p_i - c_i||² over the stored books, px²."""
    stored = np.asarray(placement, dtype=float)[: instance.n_books, :2]
    return float(((stored - instance.stored_poses[:, :2]) ** 2).sum())


def _geometry_violations(
    instance: Instance, placement: np.ndarray, tol: Tolerances, sizes: np.ndarray | None = None
) -> list[Violation]:
    """Every geometric violation, in the order overlaps (by pair), then per book outside, floor, upright.

    Vectorised over books and pairs; the arithmetic is that of ``geometry.penetration_depth``,
    ``outside_distance`` and ``floor_gap``, so the amounts are the same numbers.
    """
    verts = vertices(instance.sizes if sizes is None else sizes, placement)  # (B, 4, 2)
    found: list[Violation] = []
    # a book that far off is outside the shelf, and said so below; it is in no pair
    near = np.flatnonzero(np.abs(placement[:, :2]).max(axis=1) <= _SIMULATION_LIMIT_PX)
    if len(near) > 1:
        first, second = _pairs(len(near))
        depth = _pair_depths(verts[near], first, second)
        for a, b, d in zip(near[first].tolist(), near[second].tolist(), depth.tolist(), strict=True):
            if d > tol.overlap_px:
                found.append(Violation("overlap", (a, b), d))
    shelf = instance.shelf
    x, y = verts[..., 0], verts[..., 1]
    # the largest of the four excesses (max is exact: the order of the maxima does not matter)
    beyond = np.maximum(np.maximum(shelf.left - x, x - shelf.right), np.maximum(-y, y - shelf.height))
    beyond = beyond.max(axis=1).tolist()
    gap = y.min(axis=1).tolist()
    cos = np.cos(placement[:, 2]).tolist()
    for i in range(len(placement)):
        if beyond[i] > tol.outside_px:
            found.append(Violation("outside_shelf", (i,), beyond[i]))
        if gap[i] > tol.floor_gap_px:
            found.append(Violation("not_on_floor", (i,), gap[i]))
        if cos[i] < tol.upright_cos:
            found.append(Violation("upside_down", (i,), cos[i]))
    return found


@functools.cache
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (first, second) of the pairs first < second of n books (read-only: cached)."""
    first, second = np.triu_indices(n, k=1)
    first.setflags(write=False)
    second.setflags(write=False)
    return first, second


def _pair_depths(verts: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Separating-axis penetration depth of the pairs (first[p], second[p]) of convex polygons.

    The same operations as ``geometry.penetration_depth`` on every pair at once.
    """
    edges = verts[:, _NEXT_VERTEX] - verts  # (B, 4, 2)
    normals = edges[..., ::-1] * _TO_NORMAL  # (-e_y, e_x)
    normals /= np.sqrt((normals * normals).sum(axis=-1, keepdims=True))  # np.linalg.norm's arithmetic
    # (owner of the axes, book, vertex, axis); matmul as in penetration_depth, for the same rounding
    proj = verts[None] @ np.swapaxes(normals, 1, 2)[:, None]
    hi, lo = proj.max(axis=2), proj.min(axis=2)  # (owner, book, axis)
    # overlap[o, i, k]: the smallest overlap of books i and k along the axes of book o
    overlap = (np.minimum(hi[:, :, None], hi[:, None]) - np.maximum(lo[:, :, None], lo[:, None])).min(axis=-1)
    return np.minimum(overlap[first, first, second], overlap[second, first, second])


def _stability_violations(
    report: StabilityReport, tol: Tolerances, limits: np.ndarray | None = None
) -> list[Violation]:
    """The motion violations of a stability report; ``limits``: per-book displacement limits, px."""
    found: list[Violation] = []
    moved, turned, on_floor = report.displacement.tolist(), report.rotation.tolist(), report.on_floor.tolist()
    most = [tol.max_displacement_px] * len(moved) if limits is None else limits.tolist()
    for i, (d, r, on) in enumerate(zip(moved, turned, on_floor, strict=True)):
        if d > most[i]:
            found.append(Violation("moved_by_physics", (i,), d))
        if r > tol.max_rotation_rad:
            found.append(Violation("turned_by_physics", (i,), r))
        if not on:
            found.append(Violation("fell_off_floor", (i,), 1.0))
    return found


@functools.lru_cache(maxsize=64)
def _rest_stop(max_displacement_px: float, max_rotation_rad: float, per_book: tuple[float, ...]) -> RestStop:
    """The early stop for these limits (frozen, so one per set of limits is kept)."""
    return RestStop(max_displacement_px, max_rotation_rad, displacement_limits=per_book)


def verify(
    instance: Instance,
    placement: np.ndarray,
    tolerances: Tolerances | None = None,
    *,
    physics: PhysicsMode = "if_feasible",
) -> Verdict:
    """Judge a placement of all N+1 books; see the module docstring for the rules.

    Args:
        instance: the problem.
        placement: (N+1, 3) poses, stored books in index order, then the book in hand.
        tolerances: how exact; ``Tolerances()`` when None.
        physics: ``"if_feasible"`` runs the stability test only when the geometry passes (the
            verdict's ``success`` is the same either way); ``"always"`` runs it for every placement
            near the shelf, to report physics violations beside geometric ones.

    Raises:
        ValueError: the placement has the wrong shape or a non-finite entry, or ``physics`` is not
            one of the two modes.
    """
    if physics not in _PHYSICS_MODES:
        raise ValueError(f"verify's physics must be one of {_PHYSICS_MODES}, got {physics!r}")
    tol = tolerances or _DEFAULT_TOLERANCES
    arr = check_placement(instance, placement)
    sizes = instance.sizes
    violations = _geometry_violations(instance, arr, tol, sizes)
    feasible = not violations
    report, stable = None, False
    if (feasible or physics == "always") and np.abs(arr[:, :2]).max() <= _SIMULATION_LIMIT_PX:
        limits = tol.displacement_limits(sizes, arr)
        per_book = () if limits is None else tuple(limits.tolist())
        stop = _rest_stop(tol.max_displacement_px, tol.max_rotation_rad, per_book) if tol.early_stop else None
        report = stability_report(instance.shelf, sizes, arr, tol.physics, tol.settle_time, stop)
        motion = _stability_violations(report, tol, limits)
        violations.extend(motion)
        stable = not motion
    with np.errstate(over="ignore", invalid="ignore"):
        f, cost = objective(instance, arr), displacement_cost(instance, arr)
    return Verdict(
        success=feasible and stable,
        feasible=feasible,
        stable=stable,
        objective=f if np.isfinite(f) else np.inf,
        cost=cost if np.isfinite(cost) else np.inf,
        violations=tuple(violations),
        stability=report,
    )
