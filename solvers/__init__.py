"""Solvers for the book placement MIBLP: leaves, each ``solve(instance, guess, trial) -> SolveResult``.

No solver builds another; chaining them (a learner's candidates, a start, a polish, a fallback) is
the composition layer's job (:mod:`bookplace.policies`).

- :mod:`solvers.model`: the MIBLP as data (layout, bounds, rows A–L, objective, exact checks);
- :mod:`solvers.relaxation`: the piecewise-McCormick relaxation (grids, binary layout, chords);
- :mod:`solvers.guesses`: zero, manual (before-scene), placement- and solution-based initial guesses;
- :mod:`solvers.result`: :class:`SolveResult`, what every solver returns, and :class:`SolverError`;
- :mod:`solvers.mpcc`: the MPCC reformulation in casadi / IPOPT;
- :mod:`solvers.admm`: ADMM between a SCIP MIQP block and an IPOPT NLP block;
- :mod:`solvers.bonmin`: the exact MIBLP given to casadi's bundled Bonmin (B-BB);
- :mod:`solvers.miqp`: the whole MIQP in SCIP, and the exact MIBLP for global references;
- :mod:`solvers.pinned_qp`: binaries → the convex QP of Algorithm 2, one backend per module;
- :mod:`solvers.polish`: the exact NLP with the modes fixed (IPOPT), from an approximate point;
- :mod:`solvers.readout`: a regressed solution vector read as a placement (no solving);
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
    "SolveResult": "solvers.result",
    "SolverError": "solvers.result",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'solvers' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
