"""The frozen reference verifiers the fast ``verify`` is checked against (tests/test_fast_verify.py).

``legacy_verify`` is ``verify`` as it was before the fast path (main at 814b22a: per-pair geometry,
a Python frame loop, the full 1 s settle, physics on every placement), kept verbatim; it must never
change. ``reference_verify`` is today's ``verify`` with its shortcuts off. The verify speed suite
(``python benchmarks/run.py verify --legacy``) times ``legacy_verify`` as "old" from here.
"""

from __future__ import annotations

import numpy as np

from bookshelf_env import Instance, Tolerances, Verdict, Violation, verify
from bookshelf_env.geometry import floor_gap, outside_distance, penetration_depth, vertices
from bookshelf_env.physics import ShelfWorld, StabilityReport
from bookshelf_env.verify import check_placement, displacement_cost, objective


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
