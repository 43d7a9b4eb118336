"""Solvers for the book placement MIBLP, each reformulation behind one interface.

- :mod:`solvers.model`: the MIBLP as data (layout, bounds, rows A–L, objective, exact checks);
- :mod:`solvers.mpcc`: the MPCC reformulation in casadi / IPOPT;
- :mod:`solvers.guesses`: zero, manual (before-scene) and placement-based initial guesses;
- :mod:`solvers.result`: :class:`SolveResult`, what every solver returns;
- :mod:`solvers.policy`: :class:`SolverPolicy`, a solver as an SB3-style policy;
- :mod:`solvers.admm`: ADMM between a SCIP MIQP block and an IPOPT NLP block;
- :mod:`solvers.bonmin`: the exact MIBLP given to casadi's bundled Bonmin (B-BB);
- :mod:`solvers.miqp`, :mod:`solvers.pinned_qp`, :mod:`solvers.polish`: the piecewise-McCormick
  MIQP (SCIP), its pinned convex QP (Algorithm 2) and the exact polish;
- :mod:`solvers.constructive`: the rule-based baseline.
"""

import importlib

# Public names and their modules, imported on first use: ``import solvers`` stays light, and
# SCIP or casadi load only when a solver that needs them is touched.
_EXPORTS = {
    "ADMMSettings": "solvers.admm",
    "ADMMSolver": "solvers.admm",
    "BonminSettings": "solvers.bonmin",
    "BonminSolver": "solvers.bonmin",
    "FAMILIES": "solvers.model",
    "BookshelfModel": "solvers.model",
    "Layout": "solvers.model",
    "ModelConfig": "solvers.model",
    "Row": "solvers.model",
    "MPCCSettings": "solvers.mpcc",
    "MPCCSolver": "solvers.mpcc",
    "SolverPolicy": "solvers.policy",
    "SolveResult": "solvers.result",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'solvers' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
