"""Seeded placements of every kind ``verify`` must judge: the verifier's own test set.

Per seeded instance (``sample_instance(np.random.default_rng(seed))``) one placement of each
family: the settled before-scene, the constructive placement, and perturbations of them that
resettle, drop, fall flat or tip, overlap a neighbour, or lean on the right wall (holding, sliding
or overlapping). It is the workload of the verify speed suite (``python benchmarks/run.py verify``)
and of the fast-verify equivalence test (``tests/test_fast_verify.py``), so both judge the same
placements.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from bookshelf_env import GeneratorConfig, Instance, sample_instance
from bookshelf_env.geometry import vertices
from solvers.constructive import constructive_placement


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


PLACEMENT_FAMILIES: dict[str, Callable[[Instance, np.random.Generator], np.ndarray]] = {
    "before": _before,
    "constructive": _constructive,
    "jittered": _jittered,
    "raised": _raised,
    "tilted": _tilted,
    "pushed": _pushed,
    "leaning": _leaning,
}


def placement_mix(n: int, seed: int, n_books: int = 3) -> list[tuple[str, Instance, np.ndarray]]:
    """``n`` (family, instance, placement) triples; the families cycle over seeds from ``seed`` up.
    ``n_books``: N of the instances (the generator's default 3 gives the same mix as before).

    Raises:
        ValueError: ``n`` < 0, or ``n_books`` outside the generator's 1..8.
    """
    if n < 0:
        raise ValueError(f"placement_mix needs n >= 0, got {n}")
    config = GeneratorConfig(n_books=n_books)
    out: list[tuple[str, Instance, np.ndarray]] = []
    k = 0
    while len(out) < n:
        inst = sample_instance(np.random.default_rng(seed + k), config)
        rng = np.random.default_rng([seed + k, 1])
        for name, family in PLACEMENT_FAMILIES.items():
            if len(out) < n:
                out.append((name, inst, family(inst, rng)))
        k += 1
    return out
