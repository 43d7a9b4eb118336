"""What a verdict pays in each ``reward_mode`` (see ``BookPlaceEnv``'s Rewards). Success is always
the verifier's; the modes differ in what a failure pays and in the scale of a success."""

from __future__ import annotations

import numpy as np

from bookshelf_env.verify import Verdict

REWARD_MODES = ("sparse", "dense", "improvement")

FAILURE_REWARD = -2.0  # sparse and dense: any failed placement; every success earns more (at least -1)

# Dense reward: a px amount counts in units of this length; rad and cos θ amounts count as they are.
DENSE_LENGTH_PX = 50.0
_DENSE_UNIT = {
    "overlap": DENSE_LENGTH_PX,
    "outside_shelf": DENSE_LENGTH_PX,
    "not_on_floor": DENSE_LENGTH_PX,
    "moved_by_physics": DENSE_LENGTH_PX,
    "turned_by_physics": 1.0,
    "fell_off_floor": 1.0,
}

# Improvement reward: the cost saved against the base placement, in units of 1000 px² (the
# constructive base costs 726 px² on average at N = 3, so rewards are of order 1); a success never
# pays below IMPROVEMENT_FLOOR and a failure pays IMPROVEMENT_FAILURE_REWARD, so any success beats
# any failure, and a failure costs as much as 3000 px² of extra displacement would.
IMPROVEMENT_SCALE_PX2 = 1000.0
IMPROVEMENT_FLOOR = -2.0
IMPROVEMENT_FAILURE_REWARD = -3.0


def violation_score(verdict: Verdict) -> float:
    """Σ of the verdict's violation amounts, each in its unit (px / 50, rad, 1 for a fall; an
    ``upside_down`` amount cos θ < 0 counts as -cos θ); 0 when there is none."""
    total = 0.0
    for v in verdict.violations:
        amount = -v.amount if v.kind == "upside_down" else v.amount / _DENSE_UNIT.get(v.kind, 1.0)
        total += max(float(amount), 0.0) if np.isfinite(amount) else np.inf
    return total


def sparse_reward(verdict: Verdict, scale: float) -> float:
    """``-cost / scale`` on success (scale N (W² + H²) puts it in [-1, 0]), else ``FAILURE_REWARD``."""
    return -verdict.cost / scale if verdict.success else FAILURE_REWARD


def dense_reward(verdict: Verdict, scale: float) -> float:
    """The dense reward of a verdict: the sparse one on success, else ``-1 - S / (1 + S)`` in (-2, -1)
    with S = :func:`violation_score` (``-2`` when S is infinite)."""
    if verdict.success:
        return -verdict.cost / scale
    score = violation_score(verdict)
    return float(FAILURE_REWARD) if not np.isfinite(score) else -1.0 - score / (1.0 + score)


def improvement_reward(verdict: Verdict, base_cost: float) -> float:
    """``max((base_cost - cost) / 1000 px², -2)`` on success, else ``-3``: 0 for a success as costly
    as the base placement, positive when the agent displaced the stored books less."""
    if not verdict.success:
        return IMPROVEMENT_FAILURE_REWARD
    return max((base_cost - verdict.cost) / IMPROVEMENT_SCALE_PX2, IMPROVEMENT_FLOOR)


def invalid_action_reward(reward_mode: str) -> float:
    """What a non-finite action (not judged) pays: the mode's failure reward."""
    return IMPROVEMENT_FAILURE_REWARD if reward_mode == "improvement" else FAILURE_REWARD
