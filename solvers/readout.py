"""A candidate solution vector read as a placement, with no solving: a learner acting alone.

``ReadoutSolver.solve(instance, x)`` returns the poses of the model vector ``x`` (e.g. a behaviour
cloning regressor's prediction) as the placement. ``found`` is True whenever a placement comes out:
a regressor claims nothing, so only ``verify`` says whether it worked.
"""

from __future__ import annotations

import time

import numpy as np

from bookshelf_env.instance import Instance
from bookshelf_env.verify import objective
from solvers.model import BookshelfModel, ModelConfig, shelf_key
from solvers.result import SolveResult


class ReadoutSolver:
    """``solve(instance, x) -> SolveResult`` with ``x``'s poses as the placement."""

    def __init__(self, model_config: ModelConfig | None = None) -> None:
        self.model_config = model_config or ModelConfig()
        self._models: dict[tuple, BookshelfModel] = {}

    def solve(self, instance: Instance, guess: np.ndarray, trial: int = 1) -> SolveResult:
        start = time.perf_counter()
        key = shelf_key(instance)
        if key not in self._models:
            self._models[key] = BookshelfModel.for_instance(instance, self.model_config)
        model = self._models[key]
        x = np.asarray(guess, dtype=float)
        if x.shape != (model.layout.n_vars,):
            n = model.layout.n_vars
            raise ValueError(f"a readout guess is a model vector x of {n} entries, got shape {x.shape}")
        placement = model.placement(x)
        elapsed = time.perf_counter() - start
        return SolveResult(
            True,
            placement,
            objective(instance, placement),
            "regressed",
            trials=trial,
            wall_time=elapsed,
            solver_time=elapsed,
            x=x,
        )
