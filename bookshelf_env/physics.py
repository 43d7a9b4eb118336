"""The shelf as a pymunk world: build it from poses, settle it, report how stable it is.

This is the only module that imports pymunk. The world lives in the optimisation frame (y up,
origin on the floor's centre), so no coordinate conversion is needed: gravity points to -y.

The simulator settings are part of the environment's version: "stable" means stable under exactly
these settings. They follow the paper's generator (formulation.md §2): gravity 1000 px/s², book
mass 5 and friction 0.1, walls with friction 1.0 and elasticity 0.5, frames of 1/60 s. Two changes
make the physics agree with the math (architecture.md): the walls and floor are thick static boxes
whose inner faces lie exactly on the shelf's bounds, and each book's rounded collision shape lies
inside its nominal W × H rectangle instead of around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymunk

from bookshelf_env.geometry import Shelf


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulator settings; changing any of them changes what "stable" means."""

    gravity: float = 1000.0  # px/s², towards -y
    frame_dt: float = 1 / 60  # s, one frame of the settle loop
    substeps: int = 4  # pymunk steps per frame
    iterations: int = 20  # contact solver iterations per step
    book_mass: float = 5.0  # per book
    book_friction: float = 0.1  # pymunk multiplies: book-book 0.01, book-wall 0.1
    wall_friction: float = 1.0
    wall_elasticity: float = 0.5
    corner_radius: float = 1.0  # px, rounding cut out of the nominal rectangle
    wall_thickness: float = 50.0  # px, thick static boxes cannot be tunnelled through

    def __post_init__(self) -> None:
        positive = ("gravity", "frame_dt", "book_mass", "wall_thickness")
        for name in positive:
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"PhysicsConfig.{name} must be positive and finite, got {value!r}")
        for name in ("substeps", "iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"PhysicsConfig.{name} must be an int >= 1, got {value!r}")
        for name in ("book_friction", "wall_friction", "wall_elasticity", "corner_radius"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"PhysicsConfig.{name} must be >= 0 and finite, got {value!r}")
        if self.corner_radius >= 5.0:
            raise ValueError(
                f"PhysicsConfig.corner_radius must be below half the thinnest book (5 px), "
                f"got {self.corner_radius!r}"
            )


@dataclass(frozen=True)
class SettleResult:
    """Outcome of :func:`settle`."""

    settled: bool  # reached the rest criterion before the time limit
    time: float  # s of simulated time used
    poses: np.ndarray  # (B, 3) final poses


@dataclass(frozen=True, eq=False)
class StabilityReport:
    """What physics did to a scene left alone for a while, per book."""

    displacement: np.ndarray  # (B,) px, final centre distance from the start
    rotation: np.ndarray  # (B,) rad, |final θ - start θ|
    on_floor: np.ndarray  # (B,) bool, touches the floor at the end
    final_poses: np.ndarray  # (B, 3)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StabilityReport):
            return NotImplemented
        return all(
            np.array_equal(getattr(self, name), getattr(other, name))
            for name in ("displacement", "rotation", "on_floor", "final_poses")
        )

    __hash__ = None  # type: ignore[assignment]

    @property
    def max_displacement(self) -> float:
        return float(self.displacement.max(initial=0.0))

    @property
    def max_rotation(self) -> float:
        return float(self.rotation.max(initial=0.0))


class ShelfWorld:
    """A pymunk space with the shelf's walls and floor and one dynamic body per book.

    Bodies are added in the order given, which fixes the solver's contact order: build a fresh
    world from poses for every check rather than copying one (copies drop cached impulses).
    """

    def __init__(
        self,
        shelf: Shelf,
        sizes: np.ndarray,
        poses: np.ndarray,
        config: PhysicsConfig | None = None,
    ) -> None:
        self.config = config or PhysicsConfig()
        self.shelf = shelf
        sizes = np.asarray(sizes, dtype=float).reshape(-1, 2)
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if len(sizes) != len(poses):
            raise ValueError(f"ShelfWorld needs one pose per book: {len(sizes)} sizes, {len(poses)} poses")
        cfg = self.config
        space = pymunk.Space()
        space.solver_mode = pymunk.SolverMode.BASELINE
        space.iterations = cfg.iterations
        space.gravity = (0.0, -cfg.gravity)
        space.sleep_time_threshold = float("inf")
        self.space = space
        self.floor = self._add_static_box(
            shelf.left - cfg.wall_thickness,
            shelf.right + cfg.wall_thickness,
            -cfg.wall_thickness,
            0.0,
        )
        self._add_static_box(shelf.left - cfg.wall_thickness, shelf.left, 0.0, shelf.height)
        self._add_static_box(shelf.right, shelf.right + cfg.wall_thickness, 0.0, shelf.height)
        self.bodies: list[pymunk.Body] = []
        self.shapes: list[pymunk.Poly] = []
        r = cfg.corner_radius
        for (w, h), (x, y, theta) in zip(sizes, poses, strict=True):
            hw, hh = w / 2 - r, h / 2 - r
            core = [(hw, hh), (hw, -hh), (-hw, -hh), (-hw, hh)]
            body = pymunk.Body(cfg.book_mass, pymunk.moment_for_poly(cfg.book_mass, core, radius=r))
            body.position = (float(x), float(y))
            body.angle = float(theta)
            shape = pymunk.Poly(body, core, radius=r)
            shape.friction = cfg.book_friction
            space.add(body, shape)
            self.bodies.append(body)
            self.shapes.append(shape)

    def _add_static_box(self, x0: float, x1: float, y0: float, y1: float) -> pymunk.Poly:
        box = pymunk.Poly(self.space.static_body, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
        box.friction = self.config.wall_friction
        box.elasticity = self.config.wall_elasticity
        self.space.add(box)
        return box

    def step_frame(self) -> None:
        """Advance one frame (``frame_dt`` s) in ``substeps`` equal pymunk steps."""
        h = self.config.frame_dt / self.config.substeps
        for _ in range(self.config.substeps):
            self.space.step(h)

    def poses(self) -> np.ndarray:
        """(B, 3) current poses; angles as pymunk integrates them (not wrapped)."""
        return np.array([(b.position.x, b.position.y, b.angle) for b in self.bodies]).reshape(-1, 3)

    def kinetic_energies(self) -> np.ndarray:
        """(B,) pymunk's kinetic energy per book (m|v|² + Iω², without the ½)."""
        return np.array([b.kinetic_energy for b in self.bodies])

    def on_floor(self) -> np.ndarray:
        """(B,) whether each book has a contact point with the floor."""
        touching = np.zeros(len(self.shapes), dtype=bool)
        for i, shape in enumerate(self.shapes):
            for hit in self.space.shape_query(shape):
                if hit.shape is self.floor and hit.contact_point_set.points:
                    touching[i] = True
        return touching


def settle(
    world: ShelfWorld,
    max_time: float = 5.0,
    ke_threshold: float = 5e-25,
    rest_frames: int = 3,
) -> SettleResult:
    """Step until every book is at rest in ``rest_frames`` frames, or ``max_time`` runs out.

    Follows the paper's ``stability_check``: a frame counts when every book's kinetic energy is
    below ``ke_threshold``; the count is cumulative, not consecutive.
    """
    frames = int(round(max_time / world.config.frame_dt))
    count = 0
    for frame in range(1, frames + 1):
        world.step_frame()
        if np.all(world.kinetic_energies() < ke_threshold):
            count += 1
            if count >= rest_frames:
                return SettleResult(True, frame * world.config.frame_dt, world.poses())
    return SettleResult(False, frames * world.config.frame_dt, world.poses())


def stability_report(
    shelf: Shelf,
    sizes: np.ndarray,
    poses: np.ndarray,
    config: PhysicsConfig | None = None,
    duration: float = 1.0,
) -> StabilityReport:
    """Build a fresh world at ``poses``, let it run ``duration`` s, and measure what moved."""
    world = ShelfWorld(shelf, sizes, poses, config)
    start = world.poses()
    for _ in range(int(round(duration / world.config.frame_dt))):
        world.step_frame()
    final = world.poses()
    displacement = np.linalg.norm(final[:, :2] - start[:, :2], axis=1)
    rotation = np.abs(final[:, 2] - start[:, 2])
    return StabilityReport(displacement, rotation, world.on_floor(), final)
