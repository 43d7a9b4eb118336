"""The composition layer: named policies built from solver leaves and learners.

:mod:`~bookplace.policies.registry` holds the names (``make_policy``, ``available_policies``,
``register_policy``, factories by import path so they reach worker processes);
:mod:`~bookplace.policies.pipelines` the built-in factories and :mod:`~bookplace.policies.builtins`
their entries; :mod:`~bookplace.policies.composites` the composite solvers and proposers;
:mod:`~bookplace.policies.mpcc_strategies` the MPCC strategies; :mod:`~bookplace.policies.solver_policy`
the :class:`SolverPolicy` that tries a proposer's candidates in order;
:mod:`~bookplace.policies.best_of` the labeller from several starts; :mod:`~bookplace.policies.paper`
the paper's Table I figures. The front door to them is the package :mod:`bookplace`
(``from bookplace import make_policy``).
"""
