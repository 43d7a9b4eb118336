"""Labels from several starts (issue 18): a best-labelled dataset's figures, and label throughput.

A dataset's verified share, which start wins, the cost saved, its throughput; and the mpcc and
best labels timed alternately on the same seeds.

With ``--best DIR`` (a ``train.py generate --label best`` dataset and its ``generate_args.json``):
the share of rows with a verified label (Wilson 95 % interval), each start's own verified share,
wins and clear wins (cheaper by more than the tie ``tie_px2`` than every other verified start) and
mean time, how often the label is the constructive placement (the exact start's safety net) or
carries MPCC multipliers, the cost saved over the manual-guess MPCC where both verify, and rows/s
per core of the last ``train.py generate`` on the folder. With ``--mpcc DIR`` the stored MPCC
labels of the same seeds are compared. With ``--interleave K``: one row of each label
(``bookplace.collect.label_instance``: generation, solves, verifies, pinned QP) on seeds 0..K-1
in one process, alternating which label goes first; rows/s/core is 1 / the mean. With
``--ipopt-share K``: the best label on seeds 1..K, and the share of its rows' wall time spent in
IPOPT's own solve calls (casadi's ``t_wall_total`` of every MPCC start) and, of that, in the NLP's
function evaluations; one over the IPOPT share bounds how much faster a row can get while IPOPT
does the same work (issue 29, item 4).

    python benchmarks/run.py labels --best runs/data/n3_best --mpcc runs/data/n3_mpcc
    python benchmarks/run.py labels --interleave 300 --n-books 3
    python benchmarks/run.py labels --ipopt-share 60
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookplace.collect import label_instance
from bookplace.evaluation.tables import wilson_interval
from learners.dataset import load


@dataclass(frozen=True)
class Args:
    best: Path | None = field(default=None, metadata={"help": "a train.py generate --label best folder"})
    mpcc: Path | None = field(default=None, metadata={"help": "an mpcc-labelled dataset to compare"})
    interleave: int = field(default=0, metadata={"help": "time both labels on this many seeds"})
    n_books: int = field(default=3, metadata={"help": "N for --interleave and --ipopt-share"})
    ipopt_share: int = field(default=0, metadata={"help": "best-label rows to split IPOPT's time from"})

    def __post_init__(self) -> None:
        if self.best is None and self.interleave < 1 and self.ipopt_share < 1:
            raise ValueError("labels needs --best DIR, --interleave K or --ipopt-share K (K >= 1)")


def _rate(metric: str, k: int, n: int, **params: object) -> list[Row]:
    lo, hi = wilson_interval(k, n)
    return [
        share(metric, k, n, **params),
        Row(f"{metric}_ci95_low", 100 * lo, "%", params),
        Row(f"{metric}_ci95_high", 100 * hi, "%", params),
    ]


def summary(best_dir: Path, mpcc_dir: Path | None = None) -> list[Row]:
    """The rows of a best-labelled dataset (module docstring)."""
    data = load(best_dir, allow_partial=True)
    if not data.starts:
        raise SystemExit(f"{best_dir} is not a --label best dataset (its spec has no 'best' entry)")
    n, starts = len(data), data.starts
    tie = data.meta["spec"]["best"]["tie_px2"]
    ok, obj = data["start_success"], data["start_objective"]
    won = np.array([starts.index(str(s)) for s in data["label_start"]])
    setting = {"n_books": int(data.meta["spec"]["n_books"]), "rows": n}
    rows = [*_rate("label_verified", int(data["success"].sum()), n, **setting)]
    for j, name in enumerate(starts):
        others = np.where(ok, obj, np.inf)
        others[:, j] = np.inf
        clear = (won == j) & data["success"] & (obj[:, j] < others.min(axis=1) - tie)
        p = {"start": name}
        rows += [
            share("start_verified", int(ok[:, j].sum()), n, **p),
            Row("wins", int((won == j).sum()), "", p),
            Row("clear_wins", int(clear.sum()), "", {**p, "tie_px2": tie}),
            Row("start_time_mean", 1e3 * float(data["start_time"][:, j].mean()), "ms", p),
        ]
    net = data["start_fallback"][np.arange(n), won]
    duals = np.all(np.isfinite(data["lam_x"]), axis=1)
    rows += [
        share("label_is_safety_net", int(net.sum()), n),
        share("label_has_multipliers", int(duals.sum()), n),
    ]
    if "mpcc_manual" in starts:
        m = starts.index("mpcc_manual")
        both = ok[:, m] & data["success"]
        saved = obj[both, m] - data["objective"][both]
        p = {"rows": int(both.sum()), "what": "over mpcc_manual where it verifies"}
        rows += [
            Row("cost_saved_mean", float(saved.mean()) if len(saved) else None, "px²", p),
            Row("cheaper_by_more_than_tie", int((saved > tie).sum()), "", p),
        ]
    rows.append(Row("label_time_mean", 1e3 * float(data["solve_time"].mean()), "ms"))
    args_path = best_dir / "generate_args.json"
    if args_path.exists():
        record = json.loads(args_path.read_text())
        s, jobs = record["summary"], record["args"]["jobs"]
        p = {
            "rows": s["rows_written"],
            "seconds": s["seconds"],
            "jobs": jobs,
            "backend": record["args"]["backend"],
        }
        rows += [
            Row("rows_per_s", s["rows_per_s"], "rows/s", p),
            Row("rows_per_s_per_core", s["rows_per_s"] / jobs, "rows/s/core", p),
        ]
    if mpcc_dir is not None:
        old = load(mpcc_dir, allow_partial=True)
        index = {int(s): i for i, s in enumerate(old["seed"])}
        idx = [index[int(s)] for s in data["seed"] if int(s) in index]
        if len(idx) != n:
            raise SystemExit(f"{mpcc_dir} lacks {n - len(idx)} of the best dataset's seeds")
        stored = old["success"][idx]
        rows += _rate("stored_mpcc_verified", int(stored.sum()), n)
        if "mpcc_manual" in starts:
            rows.append(
                share(
                    "mpcc_manual_agrees_with_stored",
                    int((stored == ok[:, starts.index("mpcc_manual")]).sum()),
                    n,
                )
            )
    return rows


def interleaved(n_books: int, n_seeds: int) -> list[Row]:
    """Per-row wall clock of the mpcc and best labels on the same seeds, alternating."""
    for label in ("mpcc", "best"):  # build each label's solvers before timing
        label_instance(0, n_books, label)
    times: dict[str, list[float]] = {"mpcc": [], "best": []}
    for seed in range(n_seeds):
        for label in ("mpcc", "best") if seed % 2 == 0 else ("best", "mpcc"):
            start = time.perf_counter()
            label_instance(seed, n_books, label)
            times[label].append(time.perf_counter() - start)
    rows = []
    for label, ts in times.items():
        p = {"label": label, "n_books": n_books, "seeds": n_seeds, "processes": 1}
        rows += [
            Row("row_time_mean", 1e3 * float(np.mean(ts)), "ms", p),
            Row("row_time_median", 1e3 * float(np.median(ts)), "ms", p),
            Row("rows_per_s_per_core", 1 / float(np.mean(ts)), "rows/s/core", p),
        ]
    rows.append(
        Row(
            "time_ratio",
            float(np.mean(times["best"]) / np.mean(times["mpcc"])),
            "x",
            {"what": "best / mpcc per row", "n_books": n_books},
        )
    )
    return rows


_STAT_EVALS = ("t_wall_nlp_f", "t_wall_nlp_g", "t_wall_nlp_grad_f", "t_wall_nlp_jac_g", "t_wall_nlp_hess_l")


def ipopt_share(n_books: int, n_seeds: int) -> list[Row]:
    """The best label's rows on seeds 1..n_seeds: the share of their wall time in IPOPT's solves."""
    from solvers.mpcc import MPCCSolver

    spent = {"ipopt": 0.0, "evaluations": 0.0, "solves": 0}
    plain = MPCCSolver.solve

    def counted(self: MPCCSolver, instance: object, guess: object = "manual", trial: int = 1) -> object:
        res = plain(self, instance, guess, trial)
        for built in self._built.values():  # the NLP just solved is the one whose clock matches
            stats = built.solver.stats()
            if stats.get("t_wall_total") == res.solver_time:
                spent["ipopt"] += res.solver_time
                spent["evaluations"] += sum(float(stats.get(k, 0.0)) for k in _STAT_EVALS)
                spent["solves"] += 1
                break
        return res

    label_instance(0, n_books, "best")  # builds the solvers: not timed
    MPCCSolver.solve = counted  # type: ignore[method-assign]
    try:
        start = time.perf_counter()
        for seed in range(1, n_seeds + 1):
            label_instance(seed, n_books, "best")
        wall = time.perf_counter() - start
    finally:
        MPCCSolver.solve = plain  # type: ignore[method-assign]
    p = {"label": "best", "n_books": n_books, "seeds": n_seeds, "mpcc_solves": spent["solves"]}
    share_ipopt = spent["ipopt"] / wall
    return [
        Row("ipopt_wall_share", 100 * share_ipopt, "%", p),
        Row("nlp_evaluation_share", 100 * spent["evaluations"] / wall, "%", p),
        Row("rows_per_s_per_core", n_seeds / wall, "rows/s/core", p),
        Row("speedup_ceiling", 1 / share_ipopt, "x", {**p, "what": "if only IPOPT's solves were left"}),
    ]


@suite("labels", Args)
def run(args: Args) -> list[Row]:
    """A best-labelled dataset's summary, and/or the mpcc and best labels timed alternately."""
    rows = summary(args.best, args.mpcc) if args.best is not None else []
    if args.interleave >= 1:
        rows += interleaved(args.n_books, args.interleave)
    if args.ipopt_share >= 1:
        rows += ipopt_share(args.n_books, args.ipopt_share)
    return rows
