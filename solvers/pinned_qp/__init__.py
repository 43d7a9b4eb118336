"""The pinned QP (Algorithm 2): a binary vector fixes modes and cells, a convex QP solves the rest.

:mod:`solvers.pinned_qp.structure` holds what depends on N, the shelf and the grids;
:mod:`solvers.pinned_qp.solver` the settings and :class:`PinnedQP`; one module per backend:
:mod:`~solvers.pinned_qp.piqp_backend` (default), :mod:`~solvers.pinned_qp.osqp_backend` (the
paper's), :mod:`~solvers.pinned_qp.qpsolvers_backend` (cross-checks).
"""

from solvers.pinned_qp.solver import PERSISTENT_BACKENDS, PIN_GROUPS, PinnedQP, PinnedQPSettings
from solvers.pinned_qp.structure import QPData, QPStructure

__all__ = ["PERSISTENT_BACKENDS", "PIN_GROUPS", "PinnedQP", "PinnedQPSettings", "QPData", "QPStructure"]
