"""The composition layer: named policies built from solver leaves and learners.

    from policies import make_policy, available_policies
    policy = make_policy("mpcc_constructive")            # Θ only, no training data
    result = policy.solve(instance)                       # a SolveResult; judge it with verify
    action, _ = policy.predict(obs)                       # SB3-style, from the observation Θ
    knn = make_policy("knn_mpcc", data=learners.dataset.load(DIR).solved(1000))

:mod:`policies.registry` holds the names (``make_policy``, ``available_policies``,
``register_policy``, factories by import path so they reach worker processes);
:mod:`policies.pipelines` the built-in pipelines; :mod:`policies.solver_policy` the
:class:`SolverPolicy` that tries a proposer's candidates in order; :mod:`policies.paper` the
paper's Table I figures; :mod:`policies.report` the tables and figures of ``evaluate.py`` (Wilson
intervals, the paper's points, PNG and PDF); :mod:`policies.cli` the dataclass → argparse mapping
of the scripts; :mod:`policies.base_placement` a policy by name as the env's residual base.
"""

from policies.base_placement import base_policy
from policies.registry import (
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
from policies.solver_policy import SolverPolicy, result_action

__all__ = [
    "PolicySpec",
    "SolverPolicy",
    "available_policies",
    "base_policy",
    "describe_policies",
    "fitted_learner",
    "learner_artifact",
    "make_learner",
    "make_policy",
    "policy_spec",
    "register_policy",
    "result_action",
]
