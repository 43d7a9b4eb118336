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

from solvers.admm import ADMMSettings, ADMMSolver
from solvers.bonmin import BonminSettings, BonminSolver
from solvers.model import FAMILIES, BookshelfModel, Layout, ModelConfig, Row
from solvers.mpcc import MPCCSettings, MPCCSolver
from solvers.policy import SolverPolicy
from solvers.result import SolveResult

__all__ = [
    "ADMMSettings",
    "ADMMSolver",
    "BonminSettings",
    "BonminSolver",
    "FAMILIES",
    "BookshelfModel",
    "Layout",
    "MPCCSettings",
    "MPCCSolver",
    "ModelConfig",
    "Row",
    "SolveResult",
    "SolverPolicy",
]
