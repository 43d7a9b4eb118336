"""The record every solver returns. A failed solve is data (found=False), never an exception."""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass, field
from typing import Any

import numpy as np

from bookshelf_env.instance import Instance


@dataclass(frozen=True, eq=False)
class SolveResult:
    """Outcome of one solve (or of a policy's sequence of trials).

    ``found`` is the solver's own claim (e.g. IPOPT "Solve_Succeeded"); whether the placement is
    a success is decided by ``bookshelf_env.verify.verify`` alone. ``max_violation`` is the
    largest violation of the exact MIBLP rows A–L at ``x`` with z rounded, px or unitless.

    One meaning each: ``objective`` is the model objective f(x; Θ) (formulation.md §4, px²,
    constant dropped) at the returned ``placement``, and None exactly when ``placement`` is None
    (the true squared displacement is ``verify``'s ``cost``). ``trials`` counts the candidates tried
    up to and including the one that produced this result: a solver leaf called on the k-th
    candidate of a sequence reports k, a policy that stopped at candidate k or ran out after k
    reports k, and 0 means nothing was tried. Every field after ``status`` is keyword-only.
    """

    found: bool
    placement: np.ndarray | None  # (N+1, 3): stored books in order, then in-hand; x, y, θ
    objective: float | None  # f of formulation.md §4, px², constant dropped
    status: str  # the backend's status string
    _: KW_ONLY
    trials: int = 1  # candidates tried up to and including the one that produced this result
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


class SolverError(RuntimeError):
    """A backend (PIQP, OSQP, SCIP, casadi) failed in a way that is not an answer: a crash or misuse.

    An infeasible or unsolved problem is not an error: it is a ``SolveResult`` with found=False.
    The backend's own exception is chained (``raise ... from e``).
    """


def result_action(result: SolveResult, instance: Instance) -> np.ndarray:
    """The env action for a solve result: its placement, else the solver's last iterate, else the
    stored books where they are and the in-hand book upright at the shelf's centre."""
    from bookshelf_env.env import placement_to_action  # the env imports heavier modules

    placement = result.placement
    if placement is None:
        placement = result.extras.get("last_placement")
    if placement is None:
        in_hand = [0.0, instance.in_hand.height / 2, 0.0]
        placement = np.vstack([instance.stored_poses, in_hand])
    return np.clip(placement_to_action(placement, instance.shelf), -1.0, 1.0)
