"""The composition layer: named policies built from solver leaves and learners.

:mod:`~bookplace.policies.registry` holds the names (``make_policy``, ``available_policies``,
``register_policy``, factories by import path so they reach worker processes);
:mod:`~bookplace.policies.pipelines` the built-in factories and :mod:`~bookplace.policies.builtins`
their entries; :mod:`~bookplace.policies.composites` the composite solvers and proposers;
:mod:`~bookplace.policies.mpcc_strategies` the MPCC strategies; :mod:`~bookplace.policies.solver_policy`
the :class:`SolverPolicy` that tries a proposer's candidates in order;
:mod:`~bookplace.policies.best_of` the labeller from several starts; :mod:`~bookplace.policies.paper`
the paper's Table I figures.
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
