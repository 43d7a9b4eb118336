"""The MIBLP as a casadi NLP, built once per (N, shelf) and re-solved with new Θ and starts.

Shared by the NLP solvers (:mod:`solvers.mpcc`, :mod:`solvers.bonmin`): the exact rows A, C and
E–L of :class:`solvers.model.BookshelfModel` as constraints g(x, Θ) (B and D are the variable
bounds), the paper's objective f(x, Θ), and the compiled ``casadi.nlpsol`` with its bounds.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from solvers.model import FAMILIES, BookshelfModel


@dataclass
class BuiltNLP:
    """One NLP, built for a given (N, shelf), re-solved with new p = Θ and x0."""

    model: BookshelfModel
    solver: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    build_time: float  # s


def build_nlp(
    model: BookshelfModel,
    name: str,
    plugin: str,
    options: Mapping[str, Any],
    extra: Callable[[Any], Sequence[tuple[Any, float, float]]] | None = None,
) -> BuiltNLP:
    """The exact rows of ``model`` under the objective f, compiled by ``casadi.nlpsol(name, plugin, ...)``;
    ``extra(x)`` adds rows (expression of the symbolic x, lb, ub) after them, e.g. a complementarity.

    Raises:
        ValueError: casadi rejects the plugin or its options (the message names them).
    """
    start = time.perf_counter()
    lay = model.layout
    x = ca.SX.sym("x", lay.n_vars)
    p = ca.SX.sym("theta", model.theta_size)
    # ---- constraints A, C, E–L: exact rows; B and D are the variable bounds ----
    rows = model.rows(x, p, [f for f in FAMILIES if f not in ("B", "D")])
    g = [r.expr for r in rows]
    lbg, ubg = [r.lb for r in rows], [r.ub for r in rows]
    for expr, lb, ub in extra(x) if extra is not None else ():
        g.append(expr)
        lbg.append(lb)
        ubg.append(ub)
    nlp = {"x": x, "p": p, "f": model.objective(x, p), "g": ca.vertcat(*g)}
    try:
        solver = ca.nlpsol(name, plugin, nlp, dict(options))
    except RuntimeError as e:
        raise ValueError(f"casadi rejected the {plugin} options {dict(options)}: {e}") from e
    lbx, ubx = model.bounds()
    return BuiltNLP(model, solver, lbx, ubx, np.array(lbg), np.array(ubg), time.perf_counter() - start)
