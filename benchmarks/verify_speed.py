"""Time ``verify`` as it was against the fast path (geometry first, early stop at rest), same placements.

Three ways per placement, interleaved and timed in process CPU time (the machine is shared):

- old: ``legacy_verify``, the code before the fast path (per-pair geometry, a Python frame loop,
  the full 1 s settle, physics run on every placement);
- full: today's ``verify`` with ``Tolerances(early_stop=False)`` and ``physics="always"``: the
  vectorised geometry and raw stepping alone; its verdicts must equal old's exactly;
- new: ``verify`` with its defaults.

The placements mix, per seeded instance (``sample_instance(np.random.default_rng(seed))``), the
families of :func:`placement_mix`: the settled before-scene, the constructive placement, and
perturbations of them that settle, slide, tip, float or overlap. It prints median and p90 ms per
verify, the speed-ups, how often the fast path skipped physics (geometry failed) or stopped early
at rest, and how many verdicts agree: ``success`` on all, violation kinds and books on the
geometrically feasible ones (on infeasible ones the fast path reports only geometry), and the
largest difference in final displacement where both ran physics.

    python benchmarks/verify_speed.py --n 300
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bookshelf_env import Instance, Tolerances, Verdict, Violation, sample_instance, verify  # noqa: E402
from bookshelf_env.geometry import floor_gap, outside_distance, penetration_depth, vertices  # noqa: E402
from bookshelf_env.physics import ShelfWorld, StabilityReport  # noqa: E402
from bookshelf_env.verify import check_placement, displacement_cost, objective  # noqa: E402
from solvers.constructive import constructive_placement  # noqa: E402


@dataclass(frozen=True)
class Args:
    n: int = 300
    """number of placements (families cycle over instances)"""
    seed: int = 1_000_000
    """first instance seed (tests use 0..199)"""
    warmup: int = 20
    """placements verified both ways before timing starts"""

    def __post_init__(self) -> None:
        if self.n < 1 or self.warmup < 0:
            raise ValueError(f"Args needs n >= 1 and warmup >= 0, got n={self.n}, warmup={self.warmup}")


def _seat(sizes: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """The pose moved vertically so that its lowest vertex lies on the floor."""
    out = np.array(pose, dtype=float)
    out[1] -= vertices(sizes[None], out[None])[0, :, 1].min()
    return out


def _before(inst: Instance, rng: np.random.Generator) -> np.ndarray:
    return np.array(inst.before_placement)


def _constructive(inst: Instance, rng: np.random.Generator) -> np.ndarray:
    return constructive_placement(inst)


def _jittered(inst: Instance, rng: np.random.Generator) -> np.ndarray:
    """The before-scene nudged by a fraction of a px and a few mrad: mostly feasible, it resettles."""
    p = np.array(inst.before_placement) + rng.normal(0.0, [0.3, 0.3, 0.01], (inst.n_books + 1, 3))
    p[:, 2] = np.clip(p[:, 2], -np.pi / 2, np.pi / 2)  # a lying book stays right side up
    return p


def _raised(inst: Instance, rng: np.random.Generator) -> np.ndarray:
    """One book of the constructive placement lifted 0.5-6 px: within δ = 1.5 px it is feasible and drops."""
    p = constructive_placement(inst)
    p[rng.integers(len(p)), 1] += rng.uniform(0.5, 6.0)
    return p


def _tilted(inst: Instance, rng: np.random.Generator) -> np.ndarray:
    """One constructive book set on a corner, tilted 0.02-0.07 rad (falls flat, moving about the
    3 px limit) or 0.1-0.5 rad (tips over or leans on a neighbour)."""
    p = constructive_placement(inst)
    i = rng.integers(len(p))
    p[i, 2] += rng.choice([-1.0, 1.0]) * (
        rng.uniform(0.02, 0.07) if rng.random() < 0.5 else rng.uniform(0.1, 0.5)
    )
    p[i] = _seat(inst.sizes[i], p[i])
    return p


def _pushed(inst: Instance, rng: np.random.Generator) -> np.ndarray:
    """The before-scene's in-hand book pushed 0-3 px into its nearest stored neighbour: overlaps."""
    p = np.array(inst.before_placement)
    dx = p[:-1, 0] - p[-1, 0]
    near = int(np.argmin(np.abs(dx)))
    p[-1, 0] += np.sign(dx[near]) * rng.uniform(0.0, 3.0)
    return p


def _leaning(inst: Instance, rng: np.random.Generator) -> np.ndarray:
    """The rightmost constructive book leaned 0.1-0.8 rad onto the right wall: holds, slides or overlaps."""
    p = constructive_placement(inst)
    i = int(np.argmax(p[:, 0]))
    pose = _seat(inst.sizes[i], np.array([0.0, 0.0, -rng.uniform(0.1, 0.8)]))
    pose[0] = inst.shelf.right - vertices(inst.sizes[i][None], pose[None])[0, :, 0].max()
    p[i] = pose
    return p


FAMILIES: dict[str, Callable[[Instance, np.random.Generator], np.ndarray]] = {
    "before": _before,
    "constructive": _constructive,
    "jittered": _jittered,
    "raised": _raised,
    "tilted": _tilted,
    "pushed": _pushed,
    "leaning": _leaning,
}


def placement_mix(n: int, seed: int) -> list[tuple[str, Instance, np.ndarray]]:
    """``n`` (family, instance, placement) triples; the families cycle over seeds from ``seed`` up."""
    out: list[tuple[str, Instance, np.ndarray]] = []
    k = 0
    while len(out) < n:
        inst = sample_instance(np.random.default_rng(seed + k))
        rng = np.random.default_rng([seed + k, 1])
        for name, family in FAMILIES.items():
            if len(out) < n:
                out.append((name, inst, family(inst, rng)))
        k += 1
    return out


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


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    for f in dataclasses.fields(Args):
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=int, default=f.default)
    args = Args(**vars(parser.parse_args()))
    mix = placement_mix(args.n, args.seed)
    ways: dict[str, Callable[[Instance, np.ndarray], Verdict]] = {
        "old: verify before the fast path": legacy_verify,
        "full: vectorised geometry, raw stepping": reference_verify,
        "new: + geometry first, early stop": verify,
    }
    for _, inst, p in mix[: args.warmup]:
        for way in ways.values():
            way(inst, p)
    ms: dict[str, list[float]] = {label: [] for label in ways}
    same, exact, frames, skipped, worst = 0, 0, [], 0, 0.0
    disagree: Counter[str] = Counter()
    for name, inst, p in mix:
        verdicts = []
        for label, way in ways.items():
            t0 = time.process_time()
            verdicts.append(way(inst, p))
            ms[label].append((time.process_time() - t0) * 1e3)
        old, full, new = verdicts
        exact += old == full
        if agree(old, new):
            same += 1
        else:
            disagree[name] += 1
        if new.stability is None:
            skipped += old.stability is not None
        else:
            frames.append(new.stability.frames)
            worst = max(worst, float(np.abs(new.stability.displacement - old.stability.displacement).max()))
    times = {label: np.array(t) for label, t in ms.items()}
    old_ms, full_ms, new_ms = times.values()
    n_frames = int(round(Tolerances().settle_time / Tolerances().physics.frame_dt))
    early = int(np.sum(np.array(frames) < n_frames))
    print(f"{len(mix)} placements ({', '.join(FAMILIES)}), seeds {args.seed}+; load {os.getloadavg()[0]:.2f}")
    print("| verify (process CPU time) | median ms | p90 ms | mean ms |\n|---|---|---|---|")
    for label, t in times.items():
        print(f"| {label} | {np.median(t):.3f} | {np.percentile(t, 90):.3f} | {t.mean():.3f} |")
    for label, base in (("old", old_ms), ("full", full_ms)):
        print(
            f"speed-up new over {label}: {np.median(base) / np.median(new_ms):.2f}x median, "
            f"{np.percentile(base, 90) / np.percentile(new_ms, 90):.2f}x p90, "
            f"{base.sum() / new_ms.sum():.2f}x total"
        )
    print(f"physics skipped (geometry failed): {skipped}/{len(mix)}")
    print(
        f"stopped early at rest: {early}/{len(frames)} simulated ({early / max(len(frames), 1):.0%}), "
        f"median {np.median(frames):.0f} of {n_frames} frames"
    )
    print(f"full == old, whole verdict: {exact}/{len(mix)}")
    print(
        f"identical verdicts, new vs old: {same}/{len(mix)}"
        + (f" (differ: {dict(disagree)})" if disagree else "")
    )
    print(f"largest final-displacement difference where both simulated: {worst:.2e} px")


if __name__ == "__main__":
    main()
