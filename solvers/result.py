"""The record every solver returns. A failed solve is data (found=False), never an exception."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class SolveResult:
    """Outcome of one solve (or of a policy's sequence of trials).

    ``found`` is the solver's own claim (e.g. IPOPT "Solve_Succeeded"); whether the placement is
    a success is decided by ``bookshelf_env.verify.verify`` alone. ``max_violation`` is the
    largest violation of the exact MIBLP rows A–L at ``x`` with z rounded, px or unitless.
    """

    found: bool
    placement: np.ndarray | None  # (N+1, 3): stored books in order, then in-hand; x, y, θ
    objective: float | None  # f of formulation.md §4, px², constant dropped
    status: str  # the backend's status string
    trials: int = 1  # 1-based index of the trial that produced this result
    wall_time: float = 0.0  # s, wall clock of the whole call (building guesses included)
    solver_time: float = 0.0  # s, as the backend reports it
    binaries: np.ndarray | None = None  # z rounded to {0, 1}, layout order
    x: np.ndarray | None = None  # full solution vector (last iterate when not found)
    max_violation: float | None = None  # max over families A–L of the exact violation at x
    violations: dict[str, float] = field(default_factory=dict)  # per family, plus "integrality"
    iterations: int | None = None  # backend iterations, when it reports them
    extras: dict[str, Any] = field(default_factory=dict)  # backend-specific (e.g. multipliers)

    def __repr__(self) -> str:
        obj = "None" if self.objective is None else f"{self.objective:.2f}"
        viol = "None" if self.max_violation is None else f"{self.max_violation:.2e}"
        return (
            f"SolveResult(found={self.found}, status={self.status!r}, objective={obj}, "
            f"max_violation={viol}, trials={self.trials}, wall_time={self.wall_time * 1e3:.1f} ms, "
            f"iterations={self.iterations})"
        )
