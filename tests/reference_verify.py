"""The frozen reference verifiers the fast ``verify`` is checked against (tests/test_fast_verify.py).

``legacy_verify`` is ``verify`` as it was before the fast path (main at 814b22a: per-pair geometry,
a Python frame loop, the full 1 s settle, physics on every placement), kept verbatim; it must never
change. ``reference_verify`` is today's ``verify`` with its shortcuts off. The verify speed suite
(``python benchmarks/run.py verify --legacy``) times ``legacy_verify`` as "old" from here.

``shelfworld_verify`` is ``verify`` at bc168af, before issue 29: the same rules and early stop, its
stability test in a world built through pymunk's Python API (``ShelfWorld``) and its floor contact
by pymunk's shape query; kept verbatim, it is the fresh-world reference of
tests/test_verify_speed.py and the "before" way of ``python benchmarks/run.py verify --before``.
"""

from __future__ import annotations

import numpy as np
from pymunk._chipmunk_cffi import lib

from bookshelf_env import Instance, Tolerances, Verdict, Violation, verify
from bookshelf_env.geometry import Shelf, floor_gap, outside_distance, penetration_depth, vertices
from bookshelf_env.physics import PhysicsConfig, RestStop, ShelfWorld, StabilityReport
from bookshelf_env.verify import (
    _PHYSICS_MODES,
    _SIMULATION_LIMIT_PX,
    PhysicsMode,
    _pairs,
    _stability_violations,
    check_placement,
    displacement_cost,
    objective,
)


def reference_verify(inst: Instance, placement: np.ndarray) -> Verdict:
    """Today's ``verify`` without its shortcuts: the full settle, physics even when the geometry fails."""
    return verify(inst, placement, Tolerances(early_stop=False), physics="always")


def legacy_verify(instance: Instance, placement: np.ndarray) -> Verdict:
    """``verify`` as it was before the fast path (main at 814b22a), kept here to time and compare."""
    tol = Tolerances(early_stop=False)
    arr = check_placement(instance, placement)
    verts = vertices(instance.sizes, arr)
    found: list[Violation] = []
    n = len(arr)
    near = np.abs(arr[:, :2]).max(axis=1) <= 1e4
    for i in range(n):
        for k in range(i + 1, n):
            if near[i] and near[k]:
                depth = penetration_depth(verts[i], verts[k])
                if depth > tol.overlap_px:
                    found.append(Violation("overlap", (i, k), depth))
    for i in range(n):
        beyond = outside_distance(verts[i], instance.shelf)
        if beyond > tol.outside_px:
            found.append(Violation("outside_shelf", (i,), beyond))
        gap = floor_gap(verts[i])
        if gap > tol.floor_gap_px:
            found.append(Violation("not_on_floor", (i,), gap))
        cos = float(np.cos(arr[i, 2]))
        if cos < tol.upright_cos:
            found.append(Violation("upside_down", (i,), cos))
    feasible, report, stable = not found, None, False
    if np.abs(arr[:, :2]).max() <= 1e4:
        world = ShelfWorld(instance.shelf, instance.sizes, arr, tol.physics)
        start = world.poses()
        for _ in range(int(round(tol.settle_time / world.config.frame_dt))):
            world.step_frame()
        final = world.poses()
        moved = np.linalg.norm(final[:, :2] - start[:, :2], axis=1)
        report = StabilityReport(moved, np.abs(final[:, 2] - start[:, 2]), world.on_floor(), final)
        motion: list[Violation] = []
        for i, (d, r, on) in enumerate(
            zip(report.displacement, report.rotation, report.on_floor, strict=True)
        ):
            if d > tol.max_displacement_px:
                motion.append(Violation("moved_by_physics", (i,), float(d)))
            if r > tol.max_rotation_rad:
                motion.append(Violation("turned_by_physics", (i,), float(r)))
            if not on:
                motion.append(Violation("fell_off_floor", (i,), 1.0))
        found.extend(motion)
        stable = not motion
    with np.errstate(over="ignore", invalid="ignore"):
        f, cost = objective(instance, arr), displacement_cost(instance, arr)
    return Verdict(
        success=feasible and stable,
        feasible=feasible,
        stable=stable,
        objective=f if np.isfinite(f) else np.inf,
        cost=cost if np.isfinite(cost) else np.inf,
        violations=tuple(found),
        stability=report,
    )


def agree(old: Verdict, new: Verdict) -> bool:
    """Same success; on feasible placements the same violations (kind and books)."""
    if old.success != new.success or old.feasible != new.feasible:
        return False
    pairs = [{(v.kind, v.books) for v in verdict.violations} for verdict in (old, new)]
    return not old.feasible or pairs[0] == pairs[1]


# verify at bc168af, before issue 29 built the stability test's world in C (physics._Scene): kept
# verbatim to test the new world against and to time as "old" (benchmarks/suites/verify.py).


def shelfworld_verify(
    instance: Instance,
    placement: np.ndarray,
    tolerances: Tolerances | None = None,
    *,
    physics: PhysicsMode = "if_feasible",
) -> Verdict:
    """``verify`` at bc168af (before issue 29), its stability test in a ``ShelfWorld``."""
    if physics not in _PHYSICS_MODES:
        raise ValueError(f"verify's physics must be one of {_PHYSICS_MODES}, got {physics!r}")
    tol = tolerances or Tolerances()
    arr = check_placement(instance, placement)
    violations = _shelfworld_geometry_violations(instance, arr, tol)
    feasible = not violations
    report, stable = None, False
    if (feasible or physics == "always") and np.abs(arr[:, :2]).max() <= _SIMULATION_LIMIT_PX:
        limits = tol.displacement_limits(instance.sizes, arr)
        per_book = () if limits is None else tuple(limits.tolist())
        stop = (
            RestStop(tol.max_displacement_px, tol.max_rotation_rad, displacement_limits=per_book)
            if tol.early_stop
            else None
        )
        report = shelfworld_stability_report(
            instance.shelf, instance.sizes, arr, tol.physics, tol.settle_time, stop
        )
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


def shelfworld_stability_report(
    shelf: Shelf,
    sizes: np.ndarray,
    poses: np.ndarray,
    config: PhysicsConfig | None = None,
    duration: float = 1.0,
    stop: RestStop | None = None,
) -> StabilityReport:
    """``physics.stability_report`` at bc168af: the world built through pymunk (``ShelfWorld``)."""
    world = ShelfWorld(shelf, sizes, poses, config)
    cfg = world.config
    frames = int(round(duration / cfg.frame_dt))
    h = cfg.frame_dt / cfg.substeps
    start = world.state()
    done = _shelfworld_run(world, frames, h, start, stop)
    final = world.state() if done else start
    displacement = np.linalg.norm(final[:, 1:3] - start[:, 1:3], axis=1)
    rotation = np.abs(final[:, 0] - start[:, 0])
    return StabilityReport(displacement, rotation, world.on_floor(), final[:, [1, 2, 0]], done)


def _shelfworld_run(
    world: ShelfWorld, frames: int, h: float, start: np.ndarray, stop: RestStop | None
) -> int:
    """Step ``world`` up to ``frames`` frames of ``substeps`` steps of ``h``; return frames done."""
    if frames == 0:
        return 0
    substeps = world.config.substeps
    space, raw = world.space, world.space._space
    step = lib.cpSpaceStep
    space.step(h)  # once through pymunk: it checks every dynamic body's mass and moment
    for _ in range(substeps - 1):
        step(raw, h)
    if stop is None:
        for _ in range((frames - 1) * substeps):
            step(raw, h)
        return frames
    cfg = world.config
    # change = |state - previous| * weight, per column θ, x, y, vx, vy, ω: the pose change over the
    # frame in px (rotation at the corners), and the stored velocity times the frame time.
    radius = np.hypot(world._core_half[:, 0], world._core_half[:, 1]) + cfg.corner_radius  # (B,) px
    ones = np.ones_like(radius)
    weight = np.column_stack(
        [radius, ones, ones, cfg.frame_dt * ones, cfg.frame_dt * ones, cfg.frame_dt * radius]
    )
    if stop.displacement_limits and len(stop.displacement_limits) != len(radius):
        raise ValueError(
            f"RestStop.displacement_limits has {len(stop.displacement_limits)} entries, "
            f"for {len(radius)} books"
        )
    limits = (
        stop.max_rotation_rad,
        np.array(stop.displacement_limits) if stop.displacement_limits else stop.max_displacement_px,
    )
    recent = np.zeros((stop.rest_frames, len(radius), 3))  # pose changes of the last frames at rest
    previous = np.zeros_like(start)  # its velocity columns stay 0
    previous[:, :3] = start[:, :3]
    change = np.empty_like(start)
    read = world.reader().read
    at_rest, last = 0, np.full_like(radius, np.inf)  # last: per-book change of the previous frame at rest
    for frame in range(1, frames):
        now = read()
        np.subtract(now, previous, out=change)
        np.abs(change, out=change)
        change *= weight
        if change.max() < stop.rest_px:
            per_book = change.max(axis=1)
            # A book speeding up is not at rest (one creeping off a balance accelerates from rest):
            # its frame starts a new count.
            growing = at_rest > 0 and bool((per_book > np.maximum(last, stop.still_px)).any())
            at_rest = 1 if growing else at_rest + 1
            last = per_book
            recent[frame % stop.rest_frames] = change[:, :3]
            if at_rest >= stop.rest_frames and _shelfworld_clear_of_limits(
                world, start, now, radius, limits, recent.max(axis=0), frames - frame, stop
            ):
                return frame
        else:
            at_rest = 0
        previous[:, :3] = now[:, :3]
        for _ in range(substeps):
            step(raw, h)
    return frames


def _shelfworld_clear_of_limits(
    world: ShelfWorld,
    start: np.ndarray,
    state: np.ndarray,
    radius: np.ndarray,
    limits: tuple[float, float | np.ndarray],
    rate: np.ndarray,
    frames_left: int,
    stop: RestStop,
) -> bool:
    """Whether every book is clear of each limit by the margins of :class:`RestStop`.

    ``limits`` are (rotation, displacement: one for every book, or (B,)); ``rate`` (B, 3) the
    largest pose changes per frame (θ at the corners, x, y; px) over the last frames at rest. The
    limits use the fixed margins or the drift at the rest threshold over the frames left, whichever
    is larger. Floor contact (lowest point at or below the floor, exactly as pymunk's query decides
    it) uses each book's own drift over the frames left, which bounds its lowest point's motion: a
    settled book sinks slowly into the floor towards the collision slop, so a fixed margin there
    would rarely let a run stop, and one would not be needed.
    """
    margin_px = max(stop.margin_px, frames_left * stop.rest_px)
    margin_rad = np.maximum(stop.margin_rad, frames_left * stop.rest_px / radius)
    moved = state[:, :3] - start[:, :3]
    rotation = np.abs(moved[:, 0])
    displacement = np.hypot(moved[:, 1], moved[:, 2])
    floor_drift = frames_left * (rate[:, 0] + rate[:, 2])
    return bool(
        np.abs(displacement - limits[1]).min() > margin_px
        and (np.abs(rotation - limits[0]) > margin_rad).all()
        and (np.abs(world.floor_clearance(state)) > floor_drift).all()
    )


_TO_NORMAL = np.array([-1.0, 1.0])
_SHELFWORLD_CORNER_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])


def _shelfworld_geometry_violations(
    instance: Instance, placement: np.ndarray, tol: Tolerances
) -> list[Violation]:
    """``verify._geometry_violations`` at bc168af."""
    verts = _shelfworld_vertices(instance.sizes, placement)  # (B, 4, 2)
    found: list[Violation] = []
    # a book that far off is outside the shelf, and said so below; it is in no pair
    near = np.flatnonzero(np.abs(placement[:, :2]).max(axis=1) <= _SIMULATION_LIMIT_PX)
    if len(near) > 1:
        first, second = _pairs(len(near))
        depth = _shelfworld_pair_depths(verts[near], first, second)
        for a, b, d in zip(near[first].tolist(), near[second].tolist(), depth.tolist(), strict=True):
            if d > tol.overlap_px:
                found.append(Violation("overlap", (a, b), d))
    shelf = instance.shelf
    x, y = verts[..., 0], verts[..., 1]
    beyond = np.stack([shelf.left - x, x - shelf.right, -y, y - shelf.height]).max(axis=(0, 2)).tolist()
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


def _shelfworld_pair_depths(verts: np.ndarray, first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """``verify._pair_depths`` at bc168af."""
    edges = verts[:, [1, 2, 3, 0]] - verts  # (B, 4, 2)
    normals = edges[..., ::-1] * _TO_NORMAL  # (-e_y, e_x)
    normals /= np.sqrt((normals * normals).sum(axis=-1, keepdims=True))  # np.linalg.norm's arithmetic
    # (owner of the axes, book, vertex, axis); matmul as in penetration_depth, for the same rounding
    proj = verts[None] @ np.swapaxes(normals, 1, 2)[:, None]
    hi, lo = proj.max(axis=2), proj.min(axis=2)  # (owner, book, axis)
    # overlap[o, i, k]: the smallest overlap of books i and k along the axes of book o
    overlap = (np.minimum(hi[:, :, None], hi[:, None]) - np.maximum(lo[:, :, None], lo[:, None])).min(axis=-1)
    return np.minimum(overlap[first, first, second], overlap[second, first, second])


def _shelfworld_vertices(sizes: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """``geometry.vertices`` at bc168af."""
    sizes = np.asarray(sizes, dtype=float).reshape(-1, 2)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    half = sizes / 2
    offsets = _SHELFWORLD_CORNER_SIGNS[None, :, :] * half[:, None, :]  # (B, 4, 2) body frame
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (B, 2, 2)
    return poses[:, None, :2] + np.einsum("bij,bkj->bki", rot, offsets)
