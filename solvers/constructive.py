"""The constructive baseline: a placement built by rule, with no optimisation.

An in-hand book taller than the shelf lies down (θ = π/2) in both steps; one that fits neither way,
or books wider than the shelf, give found=False.

1. Gap: leave every stored book where it is and stand the book in hand upright in the free gap
   (between the stored books' horizontal extents, or between a book and a wall) that fits it,
   choosing the widest such gap and centring the book in it. Cost 0.
2. Otherwise, stand every book upright side by side, in the stored books' left-to-right order
   with the book in hand inserted where it moves the stored books least, spreading the spare
   width evenly between books and walls. N + 1 books of at most 40 px fit a 176 px shelf, so this
   always exists for generated instances: it is the proof that every instance is feasible, and the
   floor row of every table.

The rule itself is geometry and lives in the world, ``bookshelf_env.gap`` (the env's residual
action mode starts from it); this module puts it behind the solver interface and re-exports it.
"""

from __future__ import annotations

import time

import numpy as np

from bookshelf_env.gap import GAP_CLEARANCE_PX as GAP_CLEARANCE_PX
from bookshelf_env.gap import constructive_placement as constructive_placement
from bookshelf_env.gap import gap_placement as gap_placement
from bookshelf_env.gap import in_hand_footprint as in_hand_footprint
from bookshelf_env.gap import upright_placement as upright_placement
from bookshelf_env.geometry import Shelf
from bookshelf_env.instance import Instance
from bookshelf_env.verify import objective
from solvers.result import SolveResult


class ConstructiveSolver:
    """The constructive baseline behind the solver interface (``solve(instance) -> SolveResult``)."""

    name = "rule"

    def solve(self, instance: Instance, guess: object = None, trial: int = 1) -> SolveResult:
        """The constructive placement; ``guess`` is ignored (the rule needs none)."""
        start = time.perf_counter()
        placement = constructive_placement(instance)
        elapsed = time.perf_counter() - start
        if placement is None:
            return SolveResult(
                False,
                None,
                None,
                "no arrangement fits (the books are wider than the shelf)",
                trials=trial,
                wall_time=elapsed,
                solver_time=elapsed,
            )
        status = "gap" if np.array_equal(placement[:-1], instance.stored_poses) else "all upright"
        return SolveResult(
            True,
            placement,
            objective(instance, placement),
            status,
            trials=trial,
            wall_time=elapsed,
            solver_time=elapsed,
        )


class ConstructiveProposer:
    """Θ alone → the constructive placement, as the one warm start for a solver.

    Needs no training and no before-scene: the instance is rebuilt from Θ. Behind the MPCC it is
    the method ``mpcc_constructive``.
    """

    def __init__(self, shelf: Shelf | None = None) -> None:
        self.shelf = shelf or Shelf()

    def fit(self, data: object = None) -> ConstructiveProposer:
        return self  # nothing to learn

    def propose(self, theta: np.ndarray, k: int) -> list[np.ndarray]:
        placement = constructive_placement(Instance.from_theta(theta, self.shelf))
        return [] if placement is None else [placement]
