"""Dataset rows: what one labelled instance holds and how each label source makes it.

A row is the instance of a seed (``sample_instance(default_rng(seed))``), its Θ, the label
solver's model solution x and multipliers, the placement, the 130-vector of binaries
(:mod:`solvers.miqp` layout), objective, solver status and time, the verify verdict (success,
feasible, stable, violation kinds) and the pinned QP of the label (found, objective, time).
:mod:`learners.dataset` stores rows in shards; this module only makes them, in worker processes.

Label ``"best"`` (:class:`policies.best_of.BestOfStarts`) fills the same columns from the winning
start, and :data:`BEST_COLUMNS` from all of them. Its ``solve_time`` is the wall clock of every
start; when the winner is the constructive placement, which has no model vector, ``x`` (and so
``binaries``) is built from its poses (:func:`solvers.guesses.guess_from_placement`); ``lam_x`` and
``lam_g`` are NaN unless an MPCC start won.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

LABELS = ("mpcc", "miqp", "best")
# each label source is a policy of the composition layer: the MPCC from the manual guess, or the
# full MIQP started from that MPCC's solution (policies.pipelines.StartedMIQP); "best" is the
# cheapest verified answer of several starts (policies.best_of.BestOfStarts, no registry name)
LABEL_POLICIES = {"mpcc": "mpcc_manual", "miqp": "miqp_full"}


# ---- the worker side: solvers live once per process ----
_SOLVERS: dict[str, Any] = {}


def _solvers(label: str, miqp_time_limit: float, n_books: int) -> dict[str, Any]:
    """The label policy (:data:`LABEL_POLICIES`) and the pinned QP that checks each label."""
    if "pinned" not in _SOLVERS:
        from solvers.pinned_qp import PinnedQP

        _SOLVERS["pinned"] = PinnedQP()
    key = (label, miqp_time_limit, n_books)
    if key not in _SOLVERS and label == "best":
        from policies.best_of import BestOfStarts

        _SOLVERS[key] = BestOfStarts(n_books)
    if key not in _SOLVERS:
        from policies import make_policy

        options = {"time_limit": miqp_time_limit} if label == "miqp" else {}
        _SOLVERS[key] = make_policy(LABEL_POLICIES[label], n_books=n_books, **options)
    return {"pinned": _SOLVERS["pinned"], "label": _SOLVERS[key]}


def label_instance(
    seed: int, n_books: int, label: str = "mpcc", miqp_time_limit: float = 60.0
) -> dict[str, Any]:
    """Generate and label the instance of ``seed``: one dataset row (:data:`COLUMNS`, and for
    ``label="best"`` also :data:`BEST_COLUMNS`)."""
    from bookshelf_env import GeneratorConfig, sample_instance, verify
    from solvers.guesses import guess_from_placement

    s = _solvers(label, miqp_time_limit, n_books)
    instance = sample_instance(np.random.default_rng(seed), GeneratorConfig(n_books=n_books))
    pinned = s["pinned"]
    layout = pinned.binary_layout(instance)
    n_vars = layout.model.layout.n_vars
    start = time.perf_counter()
    res = s["label"].solve(instance)
    solve_time = time.perf_counter() - start
    res_x = res.x
    if label == "best" and res_x is None and res.placement is not None:
        # the constructive placement (a start's safety net) has no model vector: its poses make one
        res_x = guess_from_placement(layout.model, instance.sizes, res.placement)
    x = res_x if res_x is not None else np.full(n_vars, np.nan)
    # the MPCC label's multipliers (NaN where the label has none, e.g. the MIQP's or a backend error)
    n_g = _mpcc_rows(n_books)
    lam_x = np.asarray(res.extras.get("lam_x", np.full(n_vars, np.nan)), dtype=float)
    lam_g = np.asarray(res.extras.get("lam_g", np.full(n_g, np.nan)), dtype=float)
    if label == "miqp" or lam_x.shape != (n_vars,) or lam_g.shape != (n_g,):
        lam_x, lam_g = np.full(n_vars, np.nan), np.full(n_g, np.nan)
    if label == "miqp" and res.binaries is not None:
        bits = res.binaries
    elif res_x is not None:
        bits = layout.encode(res_x)
    else:
        bits = np.zeros(layout.n_bits, dtype=np.int8)
    placement = res.placement if res.placement is not None else np.full((n_books + 1, 3), np.nan)
    if label == "best":  # the winner's placement, verified already when the starts were judged
        verdict = res.extras["best_of"]["verdict"]
    else:
        verdict = verify(instance, res.placement) if res.placement is not None else None
    qp = pinned.solve(instance, bits) if res_x is not None else None
    row = {
        "seed": seed,
        "theta": instance.theta,
        "x": x,
        "lam_x": lam_x,
        "lam_g": lam_g,
        "placement": placement,
        "binaries": np.asarray(bits, dtype=np.int8),
        "objective": np.nan if res.objective is None else res.objective,
        "found": res.found,
        "status": res.status,
        "solve_time": solve_time,
        "success": bool(verdict and verdict.success),
        "feasible": bool(verdict and verdict.feasible),
        "stable": bool(verdict and verdict.stable),
        "violations": ",".join(sorted(verdict.kinds())) if verdict else "not_found",
        "pinned_found": bool(qp and qp.found),
        "pinned_objective": np.nan if qp is None or qp.objective is None else qp.objective,
        "pinned_time": np.nan if qp is None else qp.wall_time,
    }
    if label == "best":
        row.update(start_columns(res.extras["best_of"]))
    return row


def start_columns(best_of: dict[str, Any]) -> dict[str, Any]:
    """The :data:`BEST_COLUMNS` of a row from a ``BestOfStarts`` result's ``extras["best_of"]``."""
    outcomes = best_of["outcomes"]
    return {
        "label_start": best_of["start"],
        "start_success": np.array([o.success for o in outcomes], dtype=bool),
        "start_objective": np.array([o.objective for o in outcomes], dtype=float),
        "start_found": np.array([o.found for o in outcomes], dtype=bool),
        "start_fallback": np.array([o.fallback for o in outcomes], dtype=bool),
        "start_time": np.array([o.time for o in outcomes], dtype=float),
    }


COLUMNS = (
    "seed",
    "theta",
    "x",
    "lam_x",
    "lam_g",
    "placement",
    "binaries",
    "objective",
    "found",
    "status",
    "solve_time",
    "success",
    "feasible",
    "stable",
    "violations",
    "pinned_found",
    "pinned_objective",
    "pinned_time",
)
# label "best" only: which start won, and per start (in the spec's "best"]["starts"] order) verify's
# verdict, the objective (px², NaN without a placement), the solver's claim, whether the start's
# safety net (the constructive placement) answered, and its wall clock in s including the verify
BEST_COLUMNS = (
    "label_start",
    "start_success",
    "start_objective",
    "start_found",
    "start_fallback",
    "start_time",
)


def columns_for(label: str) -> tuple[str, ...]:
    """The columns every shard of a ``label`` dataset holds."""
    if label not in LABELS:
        raise ValueError(f"unknown label {label!r}; known: {LABELS}")
    return COLUMNS + BEST_COLUMNS if label == "best" else COLUMNS


_N_ROWS: dict[int, int] = {}


def _mpcc_rows(n_books: int) -> int:
    """Rows of the MPCC's g for N (the length of lam_g): families A, C, E–L plus one per binary."""
    if n_books not in _N_ROWS:
        from solvers.model import FAMILIES, BookshelfModel

        model = BookshelfModel(n_books)
        rows = model.rows(np.zeros(model.layout.n_vars), np.ones(model.theta_size),
                          [f for f in FAMILIES if f not in ("B", "D")])  # fmt: skip
        _N_ROWS[n_books] = len(rows) + model.layout.n_binaries
    return _N_ROWS[n_books]
