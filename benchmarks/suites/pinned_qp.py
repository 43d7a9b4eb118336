"""Pinned-QP backends: speed and correct infeasibility answers (issue 4).

Candidates: for each test instance (seeds 1 000 000 + i) its own label (the MPCC solution from the
manual guess mapped to modes and sections: mostly feasible) and the labels of ``--wrong`` other
instances (mostly infeasible), in the order a policy would try them. Every backend sees the same
candidates. Ground truth: a candidate is feasible if any backend returned a point that satisfies
the QP's rows (checked by ``PinnedQP``, not taken from the backend); a backend's "infeasible" on
such a candidate is a false infeasible, its "solved" with a point that fails the check a false
feasible. Time per trial: the wall clock of ``PinnedQP.solve`` (data update, solve, check), the
best of ``--repeat`` timed passes after one untimed pass; median and p99 over trials.

    python benchmarks/run.py pinned_qp --n 50 --wrong 3 --repeat 3
    python benchmarks/run.py pinned_qp --n 30 --backends piqp
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from harness import Row, suite

from bookshelf_env import sample_instance
from solvers.mpcc import MPCCSolver
from solvers.pinned_qp import PinnedQP, PinnedQPSettings

BACKENDS = (
    ("piqp", "corners"),
    ("piqp", "envelope"),
    ("osqp", "corners"),
    ("osqp", "envelope"),
    ("qpsolvers:piqp", "corners"),
    ("qpsolvers:osqp", "corners"),
    ("qpsolvers:clarabel", "corners"),
    ("qpsolvers:clarabel", "envelope"),
    ("qpsolvers:daqp", "envelope"),
    ("qpsolvers:highs", "corners"),
    ("qpsolvers:highs", "envelope"),
)  # HiGHS gets a 1 s limit per solve: it is slow
INFEASIBLE = ("primal_infeasible", "primal infeasible", "not found")
SOLVED = ("solved", "optimal", "solved inaccurate")


@dataclass(frozen=True)
class Args:
    n: int = field(default=50, metadata={"help": "test instances (seeds 1 000 000 + i)"})
    wrong: int = field(default=3, metadata={"help": "other instances' labels per instance"})
    repeat: int = field(default=3, metadata={"help": "timed passes over all candidates"})
    backends: tuple[str, ...] = field(default=(), metadata={"help": "subset: backend or backend/form"})

    def __post_init__(self) -> None:
        if self.n < 2 or self.wrong < 0 or self.repeat < 1:
            raise ValueError(
                f"pinned_qp needs n >= 2, wrong >= 0, repeat >= 1, got {self.n}, {self.wrong}, {self.repeat}"
            )


@suite("pinned_qp", Args)
def run(args: Args) -> list[Row]:
    """Per backend and product form: trial times (feasible, infeasible) and wrong answers."""
    insts = [sample_instance(np.random.default_rng(1_000_000 + i)) for i in range(args.n)]
    mpcc, ref = MPCCSolver(), PinnedQP()
    labels = []
    for inst in insts:
        r = mpcc.solve(inst, "manual")
        labels.append(ref.binary_layout(inst).encode(r.x) if r.x is not None else None)
    rng = np.random.default_rng(0)
    cands = []  # (instance index, label index)
    for i in range(args.n):
        if labels[i] is not None:
            cands.append((i, i))
        others = [j for j in range(args.n) if j != i and labels[j] is not None]
        cands += [(i, int(j)) for j in rng.choice(others, size=min(args.wrong, len(others)), replace=False)]
    want = set(args.backends)
    chosen = [b for b in BACKENDS if not want or f"{b[0]}/{b[1]}" in want or b[0] in want]
    results = {}
    for backend, form in chosen:
        opts = {"time_limit": 1.0, "output_flag": False} if backend == "qpsolvers:highs" else {}
        qp = PinnedQP(PinnedQPSettings(backend=backend, product_form=form, backend_options=opts))
        claims, found, times = [], [], []
        for rep in range(args.repeat + 1):
            for i, j in cands:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    r = qp.solve(insts[i], labels[j])
                if rep == 0:
                    claims.append(r.status)
                    found.append(r.found)
                else:
                    times.append(r.wall_time)
        results[(backend, form)] = (claims, np.array(found), np.array(times).reshape(args.repeat, -1))
    truth = np.any([v[1] for v in results.values()], axis=0)
    rows = [
        Row("candidates", len(cands), "", {"feasible": int(truth.sum()), "infeasible": int((~truth).sum())})
    ]
    for (backend, form), (claims, found, times) in results.items():
        t = times.min(axis=0) * 1e3  # the best timed pass per trial
        tf, ti = t[truth], t[~truth]
        solved_claim = np.array([c in SOLVED for c in claims])
        p = {"backend": backend, "form": form}
        rows += [
            Row("median_feasible", float(np.median(tf)) if len(tf) else None, "ms", p),
            Row("p99_feasible", float(np.percentile(tf, 99)) if len(tf) else None, "ms", p),
            Row("median_infeasible", float(np.median(ti)) if len(ti) else None, "ms", p),
            Row("p99_infeasible", float(np.percentile(ti, 99)) if len(ti) else None, "ms", p),
            Row("found", int(found.sum()), "", {**p, "of_feasible": int(truth.sum())}),
            Row("false_infeasible", int(np.sum(truth & ~found)), "", p),
            Row(
                "false_feasible",
                int(np.sum(~truth & solved_claim)) + int(np.sum(truth & solved_claim & ~found)),
                "",
                p,
            ),
            Row(
                "other_status",
                sum(1 for c, tr in zip(claims, truth, strict=True) if not tr and c not in INFEASIBLE),
                "",
                p,
            ),
        ]
    return rows
