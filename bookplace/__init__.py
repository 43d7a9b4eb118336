"""bookplace: learning-accelerated book placement planning, the application layer.

The front door to the methods (the composition layer, :mod:`bookplace.policies`):

    from bookplace import make_policy, available_policies, register_policy
    policy = make_policy("mpcc_constructive")   # Θ only, no training data
    result = policy.solve(instance)              # a SolveResult; judge it with bookshelf_env.verify
    action, _ = policy.predict(obs)              # SB3-style, from the observation Θ

Beside it: :mod:`bookplace.collect` (labelled datasets: ``train.py generate``),
:mod:`bookplace.evaluation` (the benchmark sweep behind ``evaluate.py``: records, identity, tables,
figures) and :mod:`bookplace.commands` (the scripts' command lines). The world, the solver leaves
and the learners are the packages ``bookshelf_env``, ``solvers`` and ``learners``.
"""

from bookplace.policies.registry import (
    PolicySpec,
    available_policies,
    describe_policies,
    fitted_learner,
    learner_artifact,
    make_learner,
    make_policy,
    policy_spec,
    register_policy,
)
from bookplace.policies.solver_policy import SolverPolicy, result_action

__all__ = [
    "PolicySpec",
    "SolverPolicy",
    "available_policies",
    "describe_policies",
    "fitted_learner",
    "learner_artifact",
    "make_learner",
    "make_policy",
    "policy_spec",
    "register_policy",
    "result_action",
]
