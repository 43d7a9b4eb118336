"""The shelf as a pymunk world: build it from poses, settle it, report how stable it is.

This is the only module that imports pymunk. The world lives in the optimisation frame (y up,
origin on the floor's centre), so no coordinate conversion is needed: gravity points to -y.

The stability test (:func:`stability_report`) builds its world with chipmunk's C API alone
(:class:`_Scene`: the C calls :class:`ShelfWorld` makes through pymunk, without pymunk's Python
objects, so a fresh world per check costs a tenth of a ``ShelfWorld``), steps chipmunk directly and
reads the books' states in one C call per frame (pymunk's own batch iterator), so that it can stop
early at rest (:class:`RestStop`) cheaply; all of it is checked bitwise against ``ShelfWorld`` and
pymunk's Python API (tests/test_fast_verify.py, tests/test_verify_speed.py).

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
from pymunk._chipmunk_cffi import ffi as _ffi
from pymunk._chipmunk_cffi import lib as _chipmunk
from pymunk.batch import BodyFields

from bookshelf_env.geometry import BOOK_SIZE_RANGE_PX, POSE_LIMIT_PX, Shelf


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
            if not _real(value) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"PhysicsConfig.{name} must be positive and finite, got {value!r}")
        if not 1e-4 <= self.frame_dt <= 0.1:  # a smaller frame makes a settle of seconds take hours
            raise ValueError(f"PhysicsConfig.frame_dt must be in [1e-4, 0.1] s, got {self.frame_dt!r}")
        for name, most in (("substeps", 100), ("iterations", 1000)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= most:
                raise ValueError(f"PhysicsConfig.{name} must be an int in 1..{most}, got {value!r}")
        for name in ("book_friction", "wall_friction", "wall_elasticity", "corner_radius"):
            value = getattr(self, name)
            if not _real(value) or not np.isfinite(value) or value < 0:
                raise ValueError(f"PhysicsConfig.{name} must be >= 0 and finite, got {value!r}")
        if self.corner_radius >= 5.0:
            raise ValueError(
                f"PhysicsConfig.corner_radius must be below half the thinnest book (5 px), "
                f"got {self.corner_radius!r}"
            )


def _real(value: object) -> bool:
    return isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool)


@dataclass(frozen=True)
class RestStop:
    """When the stability test may end before its full duration without changing its verdict.

    At rest: for ``rest_frames`` consecutive frames every book's stored velocity (times
    ``frame_dt``) and its pose change over the frame are below ``rest_px`` (per centre coordinate,
    and for rotation at the collision shape's farthest point), and no book speeds up from one of
    those frames to the next (unless it moves less than ``still_px``). Both velocity and pose are
    needed: chipmunk's overlap correction moves bodies whose stored velocity is zero, so a
    velocity-only rule (or pymunk's sleeping) stops while books are still being pushed apart. The
    speeding-up test catches a book creeping off a balance, which accelerates from rest.

    At rest it stops only if no book is near a limit of the verdict: displacement and rotation
    from the start must be further from ``max_displacement_px`` and ``max_rotation_rad`` than
    ``margin_px`` and ``margin_rad``, or than the drift at the rest threshold over the frames left
    if that is larger; and a book's lowest point must be further from the floor than its own
    drift over the frames left (floor contact, and so ``on_floor``, cannot change). Otherwise the
    run goes on, to the full duration if need be; it never stops because a book passed a limit
    (books overshoot and come back).

    ``displacement_limits`` gives each book its own displacement limit instead (``Tolerances`` of
    BookPlace-v1 allow a book within ε of flat the motion of falling flat); empty: every book has
    ``max_displacement_px``.
    """

    max_displacement_px: float  # the verdict's limits (verify's Tolerances)
    max_rotation_rad: float
    rest_px: float = 1e-3  # px per frame
    rest_frames: int = 3  # consecutive frames at rest
    margin_px: float = 0.05  # px from the displacement limit, at least
    margin_rad: float = 1e-3  # rad from the rotation limit, at least
    still_px: float = 1e-9  # px per frame: a book moving less is still, even if its motion grows
    displacement_limits: tuple[float, ...] = ()  # px per book, in place of max_displacement_px

    def __post_init__(self) -> None:
        object.__setattr__(self, "displacement_limits", tuple(float(v) for v in self.displacement_limits))
        if not all(np.isfinite(v) and v >= 0 for v in self.displacement_limits):
            raise ValueError(
                f"RestStop.displacement_limits must be >= 0 and finite, got {self.displacement_limits!r}"
            )
        for name in (
            "max_displacement_px",
            "max_rotation_rad",
            "rest_px",
            "margin_px",
            "margin_rad",
            "still_px",
        ):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"RestStop.{name} must be >= 0 and finite, got {value!r}")
        if not isinstance(self.rest_frames, int) or self.rest_frames < 1:
            raise ValueError(f"RestStop.rest_frames must be an int >= 1, got {self.rest_frames!r}")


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
    frames: int = 0  # frames simulated: fewer than the full duration when a RestStop ended it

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


def checked_bodies(sizes: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``sizes`` (B, 2) and ``poses`` (B, 3) as float arrays, checked before chipmunk sees them: a book
    of zero, negative or non-finite size aborts the interpreter there (a zero moment of inertia),
    and a huge or non-finite pose is simulated into nonsense.

    Raises:
        ValueError: wrong shapes, a size outside ``BOOK_SIZE_RANGE_PX``, a non-finite pose or a
            position beyond ``POSE_LIMIT_PX``; the message names the book. An angle beyond ±π is taken
            modulo a full turn, into [-π, π) (the same pose; a huge one would lose chipmunk's precision).
    """
    try:
        sizes = np.array(sizes, dtype=float)
        poses = np.array(poses, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"book sizes and poses must be arrays of numbers: {e}") from None
    if sizes.ndim != 2 or sizes.shape[1:] != (2,) or poses.ndim != 2 or poses.shape[1:] != (3,):
        raise ValueError(f"sizes must be (B, 2) and poses (B, 3), got {sizes.shape} and {poses.shape}")
    if len(sizes) != len(poses) or len(sizes) == 0:
        raise ValueError(f"one pose per book and at least one book: {len(sizes)} sizes, {len(poses)} poses")
    lo, hi = BOOK_SIZE_RANGE_PX
    for i, (w, h) in enumerate(sizes):
        if not (np.isfinite(w) and np.isfinite(h) and lo <= w <= hi and lo <= h <= hi):
            raise ValueError(f"book {i} has size {w:g} × {h:g} px; each side must be in [{lo:g}, {hi:g}] px")
    for i, (x, y, theta) in enumerate(poses):
        if not np.all(np.isfinite((x, y, theta))):
            raise ValueError(f"book {i} has a non-finite pose ({x:g}, {y:g}, {theta:g})")
        if max(abs(x), abs(y)) > POSE_LIMIT_PX:
            raise ValueError(f"book {i} is at ({x:g}, {y:g}): |x|, |y| must be at most {POSE_LIMIT_PX:g} px")
    turned = np.abs(poses[:, 2]) > np.pi  # only those: the reduction is not bitwise exact for the rest
    poses[turned, 2] = (poses[turned, 2] + np.pi) % (2 * np.pi) - np.pi
    return sizes, poses


def _checked_quickly(sizes: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`checked_bodies`, with its per-book tests done on whole arrays when every book passes."""
    lo, hi = BOOK_SIZE_RANGE_PX
    try:
        s, p = np.array(sizes, dtype=float), np.array(poses, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return checked_bodies(sizes, poses)
    if not (
        s.ndim == 2
        and s.shape[1] == 2
        and p.ndim == 2
        and p.shape[1] == 3
        and 0 < len(s) == len(p)
        and np.isfinite(s).all()
        and np.isfinite(p).all()
        and ((s >= lo) & (s <= hi)).all()
        and np.abs(p[:, :2]).max() <= POSE_LIMIT_PX
    ):
        return checked_bodies(sizes, poses)  # which says what is wrong
    turned = np.abs(p[:, 2]) > np.pi
    if turned.any():
        p[turned, 2] = (p[turned, 2] + np.pi) % (2 * np.pi) - np.pi
    return s, p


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
        if not isinstance(self.config, PhysicsConfig):
            raise ValueError(f"ShelfWorld.config must be a PhysicsConfig, got {config!r}")
        if not isinstance(shelf, Shelf):
            raise ValueError(f"ShelfWorld.shelf must be a Shelf, got {shelf!r}")
        self.shelf = shelf
        sizes, poses = checked_bodies(sizes, poses)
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
        self._core_half = np.column_stack([sizes[:, 0] / 2 - r, sizes[:, 1] / 2 - r])  # (B, 2) px
        self._reader: _StateReader | None = None  # made on first use: settle() does not need it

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

    def state(self) -> np.ndarray:
        """(B, 6) rows θ, x, y, vx, vy, ω of every book (a copy), read in one C call."""
        return self.reader().read().copy()

    def reader(self) -> _StateReader:
        """This world's state reader (see :class:`_StateReader`)."""
        if self._reader is None:
            self._reader = _StateReader(self.space, self.bodies)
        return self._reader

    def floor_clearance(self, state: np.ndarray) -> np.ndarray:
        """(B,) height of each rounded collision shape's lowest point above the floor, px."""
        c, s = np.abs(np.cos(state[:, 0])), np.abs(np.sin(state[:, 0]))
        hw, hh = self._core_half[:, 0], self._core_half[:, 1]
        return state[:, 2] - hw * s - hh * c - self.config.corner_radius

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


class _StateReader:
    """θ, x, y, vx, vy, ω of every book in one C call, into one fixed array: for per-frame checks.

    It drives pymunk's batch iterator (``pymunk.batch.get_space_bodies``) with arrays it owns and
    frees (``pymunk.batch.Buffer`` never frees its own, a leak per world). The iteration order and
    the packing are checked against the bodies once, at construction.
    """

    _FIELDS = BodyFields.ANGLE | BodyFields.POSITION | BodyFields.VELOCITY | BodyFields.ANGULAR_VELOCITY
    _layout_checked = False

    def __init__(self, space: pymunk.Space, bodies: list[pymunk.Body]) -> None:
        n = len(bodies)
        # Room for every body of the space (the books and the static body) and more: the iterator
        # grows an array one slot before it is full, and a grown array would move under the view.
        self._floats = _ffi.gc(_chipmunk.pmFloatArrayNew(6 * (n + 4)), _chipmunk.pmFloatArrayFree)
        self._ints = _ffi.gc(_chipmunk.pmIntArrayNew(n + 4), _chipmunk.pmIntArrayFree)
        self._data = _ffi.new("pmBatchedData *")
        self._data.floatArray, self._data.intArray = self._floats, self._ints
        self._owner, self._space = space, space._space  # the pymunk Space owns the C space: keep it alive
        self._each = _ffi.addressof(_chipmunk, "pmSpaceBodyGetIteratorFuncBatched")
        self._data.fields = (self._FIELDS | BodyFields.BODY_ID).value
        self._call()
        ids = [int(self._ints.arr[k]) for k in range(min(n, self._ints.num))]
        assert ids == [b.id for b in bodies], "pymunk's body iteration order is not the books' order"
        self._data.fields = self._FIELDS.value
        address = self._floats.arr
        self._view = np.frombuffer(_ffi.buffer(address, _ffi.sizeof("cpFloat") * 6 * n), dtype=float)
        self._view = self._view.reshape(n, 6)
        if not _StateReader._layout_checked:  # the packing cannot change within a process
            expected = [(b.angle, *b.position, *b.velocity, b.angular_velocity) for b in bodies]
            assert np.array_equal(self.read(), np.array(expected).reshape(n, 6)), "batch layout changed"
            assert self._floats.arr == address, "the batch array moved"
            _StateReader._layout_checked = True

    def _call(self) -> None:
        self._floats.num = self._ints.num = 0
        _chipmunk.cpSpaceEachBody(self._space, self._each, self._data)

    def read(self) -> np.ndarray:
        """The current (B, 6) state: a view, overwritten by the next read; valid while the world lives."""
        self._call()
        return self._view


_IDENTITY = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0)  # cpTransform a, b, c, d, tx, ty: pymunk's Transform.identity()


class _Scene:
    """The world of :class:`ShelfWorld`, built with chipmunk's C API alone, for the stability test.

    ``ShelfWorld`` spends most of its construction in pymunk's Python objects (bodies, shapes,
    handles, weak references) and its end in pymunk's shape query; this makes the same C calls with
    the same numbers in the same order (space settings, the static body and its three boxes, then
    per book ``cpMomentForPoly``, ``cpBodyNew``, position, angle, ``cpPolyShapeNew``, friction, add),
    so chipmunk holds the same world bit for bit; a new one per check, so no state is carried from
    one check to the next. It owns its C objects and frees them on ``close`` (a context manager).
    The state is read as :class:`_StateReader` reads it, in one batched call.
    """

    _FIELDS = _StateReader._FIELDS.value
    _layout_checked = False

    def __init__(self, shelf: Shelf, sizes: np.ndarray, poses: np.ndarray, config: PhysicsConfig) -> None:
        """``sizes`` and ``poses`` as :func:`checked_bodies` returns them."""
        cp, cfg = _chipmunk, config
        self.config = config
        self._bodies: list = []  # in the space, to remove and free (the static body first)
        self._shapes: list = []
        self.space = cp.cpSpaceNew()
        self._floats = self._ints = None
        try:
            self._build(shelf, sizes, poses, cfg)
            self._reader(len(sizes))
        except BaseException:
            self.close()
            raise
        r = cfg.corner_radius
        self.core_half = sizes / 2 - r  # (B, 2) px, as ShelfWorld's columns

    def _reader(self, n: int) -> None:
        """The batch arrays and their (n, 6) view; the layout checked once per process."""
        cp = _chipmunk
        # Room for every body (the books and the static body) and more: the iterator grows an array
        # one slot before it is full, and a grown array would move under the view.
        self._floats = cp.pmFloatArrayNew(6 * (n + 4))
        self._ints = cp.pmIntArrayNew(n + 4)
        self._data = _ffi.new("pmBatchedData *")
        self._data.floatArray, self._data.intArray = self._floats, self._ints
        self._data.fields = self._FIELDS
        self._each = _ffi.addressof(cp, "pmSpaceBodyGetIteratorFuncBatched")
        buffer = _ffi.buffer(self._floats.arr, _ffi.sizeof("cpFloat") * 6 * n)
        self._view = np.frombuffer(buffer, dtype=float).reshape(n, 6)
        if not _Scene._layout_checked:  # chipmunk's body order and pymunk's packing
            self._check_layout()

    def _build(self, shelf: Shelf, sizes: np.ndarray, poses: np.ndarray, cfg: PhysicsConfig) -> None:
        cp, space = _chipmunk, self.space
        if not cp.cpSpaceSetContactSolver(space, cp.CP_CONTACT_SOLVER_BASELINE):
            raise RuntimeError("chipmunk could not select its baseline contact solver")
        cp.cpSpaceSetIterations(space, cfg.iterations)
        cp.cpSpaceSetGravity(space, (0.0, -cfg.gravity))
        cp.cpSpaceSetSleepTimeThreshold(space, float("inf"))
        static = cp.cpBodyNewStatic()
        cp.cpSpaceAddBody(space, static)
        self._bodies.append(static)
        t = cfg.wall_thickness
        for x0, x1, y0, y1 in (
            (shelf.left - t, shelf.right + t, -t, 0.0),  # the floor
            (shelf.left - t, shelf.left, 0.0, shelf.height),
            (shelf.right, shelf.right + t, 0.0, shelf.height),
        ):
            box = cp.cpPolyShapeNew(static, 4, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)], _IDENTITY, 0.0)
            cp.cpShapeSetFriction(box, cfg.wall_friction)
            cp.cpShapeSetElasticity(box, cfg.wall_elasticity)
            cp.cpSpaceAddShape(space, box)
            self._shapes.append(box)
        self._floor = self._shapes[0]
        self._books: list = []
        r, m = cfg.corner_radius, cfg.book_mass
        for (w, h), (x, y, theta) in zip(sizes.tolist(), poses.tolist(), strict=True):
            hw, hh = w / 2 - r, h / 2 - r
            core = [(hw, hh), (hw, -hh), (-hw, -hh), (-hw, hh)]
            body = cp.cpBodyNew(m, cp.cpMomentForPoly(m, 4, core, (0.0, 0.0), r))
            cp.cpBodySetPosition(body, (x, y))
            cp.cpBodySetAngle(body, theta)
            shape = cp.cpPolyShapeNew(body, 4, core, _IDENTITY, r)
            cp.cpShapeSetFriction(shape, cfg.book_friction)
            cp.cpSpaceAddBody(space, body)
            self._bodies.append(body)
            cp.cpSpaceAddShape(space, shape)
            self._shapes.append(shape)
            self._books.append(shape)

    def _check_layout(self) -> None:
        cp = _chipmunk
        expected = []
        for body in self._bodies[1:]:
            p, v = cp.cpBodyGetPosition(body), cp.cpBodyGetVelocity(body)
            expected.append((cp.cpBodyGetAngle(body), p.x, p.y, v.x, v.y, cp.cpBodyGetAngularVelocity(body)))
        address = self._floats.arr
        assert np.array_equal(self.read(), np.array(expected).reshape(-1, 6)), "batch layout changed"
        assert self._floats.arr == address, "the batch array moved"
        _Scene._layout_checked = True

    def __enter__(self) -> _Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Free every C object (as pymunk does: shapes and bodies out of the space, then all freed)."""
        cp, space = _chipmunk, self.space
        if space is None:
            return
        self.space = None
        for shape in self._shapes:
            cp.cpSpaceRemoveShape(space, shape)
        for body in self._bodies:
            cp.cpSpaceRemoveBody(space, body)
        cp.cpSpaceFree(space)
        for shape in self._shapes:
            cp.cpShapeFree(shape)
        for body in self._bodies:
            cp.cpBodyFree(body)
        self._shapes, self._bodies, self._books = [], [], []
        self._view = None
        if self._floats is not None:
            cp.pmFloatArrayFree(self._floats)
        if self._ints is not None:
            cp.pmIntArrayFree(self._ints)
        self._floats = self._ints = None

    def read(self) -> np.ndarray:
        """The current (B, 6) state θ, x, y, vx, vy, ω: a view, overwritten by the next read."""
        self._floats.num = self._ints.num = 0
        _chipmunk.cpSpaceEachBody(self.space, self._each, self._data)
        return self._view

    def on_floor(self) -> np.ndarray:
        """(B,) whether each book has a contact point with the floor: ``ShelfWorld.on_floor``'s query
        (``cpSpaceShapeQuery`` collides a shape with each one whose bounding box meets its own)."""
        cp, floor = _chipmunk, self._floor
        floor_bb = cp.cpShapeGetBB(floor)
        return np.array(
            [
                bool(cp.cpBBIntersects(cp.cpShapeCacheBB(shape), floor_bb))
                and cp.cpShapesCollide(shape, floor).count > 0
                for shape in self._books
            ],
            dtype=bool,
        )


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
    stop: RestStop | None = None,
) -> StabilityReport:
    """Build a fresh world at ``poses``, let it run ``duration`` s, and measure what moved.

    With ``stop`` the run may end early at rest (see :class:`RestStop`); without it every frame is
    simulated. The world is a :class:`_Scene`: the chipmunk space :class:`ShelfWorld` builds, made
    by the same C calls without pymunk's Python objects, and stepped by ``cpSpaceStep`` directly,
    which is what ``Space.step`` does without its Python bookkeeping (no callbacks or deferred
    additions exist here); so the physics is bitwise that of frame-by-frame
    ``ShelfWorld.step_frame`` (tests/test_fast_verify.py, tests/test_verify_speed.py).
    """
    cfg = config or PhysicsConfig()
    if not isinstance(cfg, PhysicsConfig):
        raise ValueError(f"ShelfWorld.config must be a PhysicsConfig, got {config!r}")
    if not isinstance(shelf, Shelf):
        raise ValueError(f"ShelfWorld.shelf must be a Shelf, got {shelf!r}")
    sizes, poses = _checked_quickly(sizes, poses)
    frames = int(round(duration / cfg.frame_dt))
    with _Scene(shelf, sizes, poses, cfg) as scene:
        start = scene.read().copy()
        done = _run(scene, frames, cfg.frame_dt / cfg.substeps, start, stop)
        final = scene.read().copy() if done else start
        on_floor = scene.on_floor()
    displacement = np.linalg.norm(final[:, 1:3] - start[:, 1:3], axis=1)
    rotation = np.abs(final[:, 0] - start[:, 0])
    return StabilityReport(displacement, rotation, on_floor, final[:, [1, 2, 0]], done)


def _run(scene: _Scene, frames: int, h: float, start: np.ndarray, stop: RestStop | None) -> int:
    """Step ``scene`` up to ``frames`` frames of ``substeps`` steps of ``h``; return frames done.

    The rest test's arithmetic is that of bc168af (tests/reference_verify.py), with fewer numpy calls
    per frame: the per-book comparisons on a few floats are done in Python, which compares alike.
    """
    if frames == 0:
        return 0
    cfg = scene.config
    substeps = cfg.substeps
    raw, step = scene.space, _chipmunk.cpSpaceStep
    for _ in range(substeps):
        step(raw, h)
    if stop is None:
        for _ in range((frames - 1) * substeps):
            step(raw, h)
        return frames
    n = len(start)
    if stop.displacement_limits and len(stop.displacement_limits) != n:
        raise ValueError(
            f"RestStop.displacement_limits has {len(stop.displacement_limits)} entries, for {n} books"
        )
    radius = np.hypot(scene.core_half[:, 0], scene.core_half[:, 1]) + cfg.corner_radius  # (B,) px
    # change = |state - previous| * weight, per column θ, x, y, vx, vy, ω: the pose change over the
    # frame in px (rotation at the corners), and the stored velocity times the frame time.
    weight = np.empty_like(start)
    weight[:, 0] = radius
    weight[:, 1:3] = 1.0
    weight[:, 3:5] = cfg.frame_dt
    weight[:, 5] = cfg.frame_dt * radius
    limits = (stop.max_rotation_rad, list(stop.displacement_limits or [stop.max_displacement_px] * n))
    rest_px, still_px, rest_frames = stop.rest_px, stop.still_px, stop.rest_frames
    radii = radius.tolist()
    recent = np.zeros((rest_frames, n, 3))  # pose changes of the last frames at rest
    previous = np.zeros_like(start)  # its velocity columns stay 0
    previous[:, :3] = start[:, :3]
    change = np.empty_like(start)
    subtract, absolute, multiply = np.subtract, np.abs, np.multiply
    read = scene.read
    at_rest, last = 0, [np.inf] * n  # last: per-book change of the previous frame at rest
    for frame in range(1, frames):
        now = read()
        subtract(now, previous, out=change)
        absolute(change, out=change)
        multiply(change, weight, out=change)
        if change.max() < rest_px:
            per_book = change.max(axis=1).tolist()
            # A book speeding up is not at rest (one creeping off a balance accelerates from rest):
            # its frame starts a new count.
            growing = at_rest > 0 and any(
                d > (b if b > still_px else still_px) for d, b in zip(per_book, last, strict=True)
            )
            at_rest = 1 if growing else at_rest + 1
            last = per_book
            recent[frame % rest_frames] = change[:, :3]
            if at_rest >= rest_frames and _clear_of_limits(
                scene, start, now, radii, limits, recent.max(axis=0), frames - frame, stop
            ):
                return frame
        else:
            at_rest = 0
        previous[:, :3] = now[:, :3]
        for _ in range(substeps):
            step(raw, h)
    return frames


def _clear_of_limits(
    world: _Scene,
    start: np.ndarray,
    state: np.ndarray,
    radius: list[float],
    limits: tuple[float, list[float]],
    rate: np.ndarray,
    frames_left: int,
    stop: RestStop,
) -> bool:
    """Whether every book is clear of each limit by the margins of :class:`RestStop`.

    ``limits`` are (rotation, displacement per book); ``rate`` (B, 3) the largest pose changes per
    frame (θ at the corners, x, y; px) over the last frames at rest. The limits use the fixed
    margins or the drift at the rest threshold over the frames left, whichever is larger. Floor
    contact (lowest point at or below the floor, exactly as pymunk's query decides it) uses each
    book's own drift over the frames left, which bounds its lowest point's motion: a settled book
    sinks slowly into the floor towards the collision slop, so a fixed margin there would rarely let
    a run stop, and one would not be needed.

    The arithmetic is bc168af's; only hypot, cos and sin are numpy's, the rest (+, -, ×, /, abs,
    min, max and comparisons, which round alike) is done on Python floats, each test only when the
    ones before it pass.
    """
    moved = state[:, :3] - start[:, :3]
    displacement = np.hypot(moved[:, 1], moved[:, 2]).tolist()
    margin_px = max(stop.margin_px, frames_left * stop.rest_px)
    if not min([abs(d - most) for d, most in zip(displacement, limits[1], strict=True)]) > margin_px:
        return False
    drift = frames_left * stop.rest_px
    for turned, r in zip(moved[:, 0].tolist(), radius, strict=True):
        if not abs(abs(turned) - limits[0]) > max(stop.margin_rad, drift / r):
            return False
    theta = state[:, 0]
    c, s = np.abs(np.cos(theta)).tolist(), np.abs(np.sin(theta)).tolist()
    r = world.config.corner_radius
    for y, (hw, hh), ci, si, (dr, _, dy) in zip(
        state[:, 2].tolist(), world.core_half.tolist(), c, s, rate.tolist(), strict=True
    ):
        if not abs(y - hw * si - hh * ci - r) > frames_left * (dr + dy):
            return False
    return True
