"""Always-feasible instances by the paper's recipe: settle N+1 books, take the most upright out.

Recipe (formulation.md §2): drop N+1 random books into the shelf from a random walk of starting
poses and let them settle; record that scene; remove the most upright book (it becomes the book in
hand); settle the rest again; reject samples that break a rule. Every rule is per draw, so each
accepted instance is an independent draw from one fixed distribution.

The paper caps "all straight" samples (every stored book within 0.05 rad of upright) at 10 % of a
run with a counter, which makes a draw depend on the draws before it. Here the cap is an acceptance
probability for all-straight draws, ``straight_accept_probability``, set from the measured natural
share q of all-straight draws so that their expected share of accepted instances is the paper's
cap c = 10 %: p = c (1 - q) / (q (1 - c)). Measured with p = 1 on 3000 instances (N = 3,
``python benchmarks/run.py generator --n 3000 --straight-accept-probability 1``): q = 11.3 %, so
p = 0.87. For other N, measure q the same way; where q <= c the cap does not bind (p = 1).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np

from bookshelf_env.geometry import (
    BOOK_SIZE_RANGE_PX,
    POSE_LIMIT_PX,
    Book,
    Shelf,
    outside_distance,
    vertices,
    wrap_angle,
)
from bookshelf_env.instance import Instance
from bookshelf_env.physics import PhysicsConfig, ShelfWorld, settle

# The seed split: training data uses seeds below this, test sets start here (evaluate.py, learners.dataset).
TEST_SEED_OFFSET = 1_000_000


class GenerationError(RuntimeError):
    """No acceptable instance within the attempt budget."""


@dataclass(frozen=True)
class GeneratorConfig:
    """Parameters of the instance distribution; the defaults are the paper's."""

    n_books: int = 3  # N stored books (N + 1 are simulated)
    shelf: Shelf | None = None  # None: width (max_width + 4)·(N + 1), height max_height + 20
    width_range: tuple[int, int] = (10, 40)  # px, integer, inclusive
    height_range: tuple[int, int] = (50, 90)  # px, integer, inclusive
    max_tilt: float = 1.2  # rad, starting tilt uniform in [-max_tilt, max_tilt]
    y_jitter: int = 20  # px, random-walk step of the starting heights
    max_removed_tilt: float = 0.2  # rad, the removed book must be this upright
    straight_tilt: float = 0.05  # rad, "straight" threshold for the all-straight rule
    straight_accept_probability: float = 0.87  # see the module docstring
    settle_time: float = 5.0  # s of simulated time per settle
    ke_threshold: float = 5e-25  # pymunk kinetic energy below which a book is at rest
    rest_frames: int = 3  # frames (cumulative) with every book at rest
    inside_tolerance: float = 1.0  # px a settled vertex may lie outside the shelf
    max_attempts: int = 1000  # draws per sample_instance call before GenerationError
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.n_books, int) or not 1 <= self.n_books <= 8:
            raise ValueError(f"GeneratorConfig.n_books must be an int in 1..8, got {self.n_books!r}")
        for name in ("y_jitter", "rest_frames", "max_attempts"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or isinstance(value, bool):
                raise ValueError(f"GeneratorConfig.{name} must be an int, got {value!r}")
        if not 0 <= self.y_jitter <= POSE_LIMIT_PX:
            raise ValueError(
                f"GeneratorConfig.y_jitter must be in [0, {POSE_LIMIT_PX:g}] px, got {self.y_jitter}"
            )
        for name in ("width_range", "height_range"):
            value = getattr(self, name)
            if not (
                isinstance(value, tuple | list)
                and len(value) == 2
                and all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in value)
            ):
                raise ValueError(f"GeneratorConfig.{name} must be a pair (lo, hi) of ints, got {value!r}")
            lo, hi = value
            if not (BOOK_SIZE_RANGE_PX[0] <= lo <= hi <= BOOK_SIZE_RANGE_PX[1]):
                raise ValueError(
                    f"GeneratorConfig.{name} must satisfy {BOOK_SIZE_RANGE_PX[0]:g} <= lo <= hi <= "
                    f"{BOOK_SIZE_RANGE_PX[1]:g} (BOOK_SIZE_RANGE_PX), got {(lo, hi)}"
                )
        for name in ("straight_accept_probability", "inside_tolerance"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or not np.isfinite(value):
                raise ValueError(f"GeneratorConfig.{name} must be a finite number, got {value!r}")
        if isinstance(self.max_tilt, numbers.Real) and self.max_tilt > np.pi:
            raise ValueError(f"GeneratorConfig.max_tilt must be at most π rad, got {self.max_tilt!r}")
        if not 0.0 <= self.straight_accept_probability <= 1.0:
            raise ValueError(
                "GeneratorConfig.straight_accept_probability must be in [0, 1], got "
                f"{self.straight_accept_probability!r}"
            )
        for name in (
            "max_tilt",
            "max_removed_tilt",
            "straight_tilt",
            "settle_time",
            "ke_threshold",
        ):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"GeneratorConfig.{name} must be positive, got {value!r}")
        if not 0 < self.settle_time <= 60.0:  # s of simulated time; more would only hang the generator
            raise ValueError(f"GeneratorConfig.settle_time must be in (0, 60] s, got {self.settle_time!r}")
        if self.max_attempts < 1 or self.rest_frames < 1:
            raise ValueError("GeneratorConfig.max_attempts and rest_frames must be >= 1")
        if not isinstance(self.physics, PhysicsConfig):
            raise ValueError(f"GeneratorConfig.physics must be a PhysicsConfig, got {self.physics!r}")
        if self.shelf is not None and not isinstance(self.shelf, Shelf):
            raise ValueError(f"GeneratorConfig.shelf must be a Shelf or None, got {self.shelf!r}")
        shelf = self.resolved_shelf
        if shelf.width / (self.n_books + 1) < 11.0:  # the starting scene's gaps need 11 px a book
            raise ValueError(
                f"GeneratorConfig.shelf width {shelf.width:g} px leaves under 11 px for each of "
                f"{self.n_books + 1} books"
            )
        if (self.n_books + 1) * self.width_range[1] > shelf.width or self.height_range[1] > shelf.height:
            raise ValueError(
                f"shelf {shelf.width}x{shelf.height} px cannot hold {self.n_books + 1} upright books "
                f"of up to {self.width_range[1]}x{self.height_range[1]} px: instances would not all "
                "be feasible"
            )

    @property
    def resolved_shelf(self) -> Shelf:
        """The shelf, derived from the size ranges when not given (176 x 110 px for N = 3)."""
        if self.shelf is not None:
            return self.shelf
        return Shelf(
            width=float((self.width_range[1] + 4) * (self.n_books + 1)),
            height=float(self.height_range[1] + 20),
        )


def _starting_scene(rng: np.random.Generator, cfg: GeneratorConfig, shelf: Shelf):
    """Sizes (B, 2) and starting poses (B, 3) of B = N + 1 books, the paper's random walk."""
    n = cfg.n_books + 1
    # Paper, screen frame: x advances by a gap s ~ randint(5, W_s/n - 6) plus W/4 either side
    # (the code's half width divided by two); y is a random walk from H_s/3 below the top.
    max_gap = int(shelf.width / n - 1.5 * 4)
    sizes = np.empty((n, 2))
    poses = np.empty((n, 3))
    rel_x, rel_y = 0.0, shelf.height / 3
    for k in range(n):
        w = int(rng.integers(cfg.width_range[0], cfg.width_range[1] + 1))
        h = int(rng.integers(cfg.height_range[0], cfg.height_range[1] + 1))
        x_screen = rel_x + int(rng.integers(5, max_gap + 1)) + w / 4
        y_screen = rel_y + int(rng.integers(-cfg.y_jitter, cfg.y_jitter + 1))
        tilt = rng.uniform(-cfg.max_tilt, cfg.max_tilt)
        rel_x, rel_y = x_screen + w / 4, y_screen
        sizes[k] = (w, h)
        # Screen frame (y down, origin top-left, 7 px of segment + corner radius) to ours.
        poses[k] = (x_screen - shelf.width / 2, shelf.height - y_screen - 7.0, -tilt)
    return sizes, poses


def _settled(shelf: Shelf, sizes: np.ndarray, poses: np.ndarray, cfg: GeneratorConfig):
    """Settle a scene; return its wrapped final poses, or None if it breaks a rule."""
    world = ShelfWorld(shelf, sizes, poses, cfg.physics)
    result = settle(world, cfg.settle_time, cfg.ke_threshold, cfg.rest_frames)
    if not result.settled or not world.on_floor().all():
        return None
    final = result.poses.copy()
    final[:, 2] = wrap_angle(final[:, 2])
    if outside_distance(vertices(sizes, final), shelf) > cfg.inside_tolerance:
        return None
    return final


def shelf_for(n_books: int) -> Shelf:
    """The default shelf of N stored books (176 × 110 px for N = 3): the one place it is derived.

    Θ does not carry the shelf, so every policy, proposer and export that sees only Θ uses this.
    """
    return GeneratorConfig(n_books=n_books).resolved_shelf


def try_sample(rng: np.random.Generator, cfg: GeneratorConfig) -> Instance | None:
    """One draw of the recipe: an Instance, or None when a rejection rule fires."""
    shelf = cfg.resolved_shelf
    sizes, start = _starting_scene(rng, cfg, shelf)
    before = _settled(shelf, sizes, start, cfg)
    if before is None:
        return None
    removed = int(np.argmin(np.abs(before[:, 2])))
    if abs(before[removed, 2]) > cfg.max_removed_tilt:
        return None
    keep = [k for k in range(len(sizes)) if k != removed]
    after = _settled(shelf, sizes[keep], before[keep], cfg)
    if after is None:
        return None
    # The straight-rule coin is tossed on every draw that reaches here, so draws stay i.i.d.
    coin = rng.random()
    if np.all(np.abs(after[:, 2]) <= cfg.straight_tilt) and coin >= cfg.straight_accept_probability:
        return None
    order = np.argsort(after[:, 0], kind="stable")  # stored books indexed left to right
    stored_sizes = sizes[keep][order]
    before_placement = np.vstack([before[keep][order], before[removed]])
    return Instance(
        shelf=shelf,
        stored=tuple(Book(float(w), float(h)) for w, h in stored_sizes),
        stored_poses=after[order],
        in_hand=Book(float(sizes[removed, 0]), float(sizes[removed, 1])),
        before_placement=before_placement,
    )


def sample_instance(rng: np.random.Generator, config: GeneratorConfig | None = None) -> Instance:
    """Draw one always-feasible instance; the same generator state gives the same instance.

    Raises:
        GenerationError: no draw passed the rejection rules within ``config.max_attempts``.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"sample_instance needs a numpy Generator (np.random.default_rng(seed)), got {type(rng)!r}"
        )
    cfg = config or GeneratorConfig()
    for _ in range(cfg.max_attempts):
        instance = try_sample(rng, cfg)
        if instance is not None:
            return instance
    raise GenerationError(f"no acceptable instance in {cfg.max_attempts} draws with {cfg}")
