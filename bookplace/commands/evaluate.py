"""``evaluate.py``'s command line: the :class:`~bookplace.evaluation.EvalConfig` fields as flags, ``--quick``,
and bad input as one line on stderr with exit code 2 (no traceback)."""

from __future__ import annotations

import sys

from bookplace.cluster import ClusterError
from bookplace.commands.flags import OneLineParser, add_dataclass_arguments, dataclass_values
from bookplace.evaluation import QUICK_METHODS, EvalConfig, InputError, evaluate
from bookplace.workers import WorkerError

USAGE = """Benchmark sweep: methods × training sizes × a fixed seeded test set, beside the paper's Table I.

    python evaluate.py --quick --out runs/quick          # a few minutes on 2 cores
    python evaluate.py --methods knn_exact knn_mpcc --out runs/full   # 400 test instances
    python evaluate.py --methods all --out runs/all      # every registered method (many hours)
    python evaluate.py --methods knn_mpcc --learner-path runs/learners/knn_n3   # a trained artifact
    python evaluate.py --fidelity --jobs 2 --out runs/fidelity --readme README.md   # Table I, row by row

Writes into --out: results.jsonl (one record per method, data size and instance; a rerun resumes
where it stopped), summary.md and summary.csv (success as judged by the project's verifier with its
Wilson 95 % interval, beside the solver's own claim, times in ms, objective, trials, and the paper's
numbers), figures as PNG and PDF, and report.html (all of it on one page that opens offline). The
methods are bookplace.available_policies(). Without --methods (or --quick, --fidelity,
--summary-only) it prints what every method would cost and asks for them: exit code 2.
"""

# Rough mean wall clock per solve [s], every attempt counted, on 2 shared cores at load 4-6: measured
# 2026-12-20 on the 400 test instances at data size 1000 for the 11 routes of the shipped best known
# (bookplace/evaluation/data/best_known_n3.json), the rest from BENCHMARKS.md's tables. Only for the
# estimate a bare run prints.
ROUGH_SOLVE_S: dict[str, float] = {
    "constructive": 0.001, "mpcc_zero": 0.5, "mpcc_manual": 0.31, "mpcc_constructive": 0.037, "admm": 1.0,
    "admm_strict": 1.0, "admm_finish": 1.1, "best_of_starts": 0.3, "bonmin": 7.0, "miqp_full": 20.0,
    "knn_mpcc": 0.38, "knn_mpcc_verified": 0.4, "knn_mpcc_fast": 0.2, "knn_miqp": 0.034,
    "knn_miqp_verified": 0.06, "knn_miqp_polish": 0.13, "bc_mpcc": 0.5, "bc_direct": 0.01, "coco_miqp": 0.06,
    "coco_miqp_verified": 0.08, "coco_miqp_small": 0.05, "knn_exact": 0.018, "knn_exact_cheapest": 0.067,
    "knn_miqp_exact": 0.055, "coco_miqp_exact": 0.02, "miqp_full_exact": 20.0, "knn_exact_diverse": 0.02,
    "knn_exact_diverse_ranked": 0.045,
}  # fmt: skip
UNKNOWN_SOLVE_S = 1.0  # a method registered since (a plugin)
LABEL_ROW_S = 0.7  # s per MPCC training row (train.py generate: 1.4 rows/s on one core, 2026-12-20)
SOLVED_FRACTION = 0.62  # of MPCC label rows, solved (1090 of 1750): a data size counts solved rows


class BareRun(ValueError):
    """evaluate.py without --methods: what it would run and roughly how long, and what to pass."""


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


def plan(config: EvalConfig) -> str:
    """What ``config`` runs and a rough time for it (from :data:`ROUGH_SOLVE_S`), in a few lines."""
    from bookplace.evaluation.training import training_dir
    from bookplace.policies.registry import available_policies, policy_spec

    methods = config.methods or tuple(available_policies())
    solves, seconds, learned = 0, 0.0, 0
    for m in methods:
        sizes = len(config.sizes) if policy_spec(m).needs_data else 1
        learned += policy_spec(m).needs_data
        solves += sizes * config.n_test
        seconds += sizes * config.n_test * ROUGH_SOLVE_S.get(m, UNKNOWN_SOLVE_S)
    text = (
        f"{len(methods)} methods ({learned} of them at data sizes {' '.join(map(str, config.sizes))}) on "
        f"{config.n_test} test instances: {solves} solves, roughly {_hours(seconds / config.jobs)} on "
        f"{config.jobs} process(es) at the per-solve times measured on 2 shared cores"
    )
    if learned:
        from learners.dataset import load

        try:
            have = len(load(training_dir(config), allow_partial=True).solved(None).theta)
        except (OSError, ValueError):
            have = 0
        need = max(config.sizes)
        if have < need:
            rows = (need - have) / SOLVED_FRACTION
            labelling = _hours(rows * LABEL_ROW_S / config.jobs)
            text += (
                f", plus labelling about {rows:.0f} training rows ({labelling}: "
                f"{training_dir(config)} holds {have} solved) and fitting the learners (CoCo: minutes a size)"
            )
    return text


def _bare(values: dict) -> bool:
    given = ("methods", "quick", "fidelity", "summary_only", "learner_path")  # learner_path: its own message
    return not any(values[k] for k in given)


def parse_args(argv: list[str] | None = None) -> EvalConfig:
    """The sweep ``argv`` asks for (``--quick``: 20 instances, 100 training rows, the quick methods)."""
    parser = OneLineParser(prog="evaluate.py", description=USAGE)
    add_dataclass_arguments(parser, EvalConfig)
    values = dataclass_values(parser.parse_args(argv), EvalConfig)
    if values["methods"] == ("all",):
        from bookplace.policies.registry import available_policies

        values["methods"] = tuple(available_policies())
    elif _bare(values):
        raise BareRun(
            "no --methods given: a bare run would evaluate every registered method, "
            + plan(EvalConfig(**values))
            + ". Choose some (--methods knn_exact knn_mpcc; the list: python -c 'import bookplace; "
            "print(bookplace.available_policies())'), or --methods all for that run, --quick (8 methods, "
            "20 instances, 100 training rows: a few minutes) or --fidelity"
        )
    if values["fidelity"]:
        from bookplace.evaluation.fidelity import fidelity_methods

        values["methods"] = values["methods"] or fidelity_methods()
    if values["quick"]:
        values["n_test"] = min(values["n_test"], 20)
        values["sizes"] = (100,)
        values["methods"] = values["methods"] or QUICK_METHODS
    return EvalConfig(**values)


def main(argv: list[str] | None = None) -> None:
    """Parse ``argv`` and run the sweep; bad flags or input files exit 2 with one line."""
    from learners.dataset import DatasetMismatchError

    try:
        args = parse_args(argv)
    except ValueError as e:  # a bad flag value: one line and the usage exit code, no traceback
        print(f"evaluate.py: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    try:
        evaluate(args)
    except (InputError, DatasetMismatchError, OSError, WorkerError, ClusterError, ImportError) as e:
        # bad input, a dead worker, a Ray cluster out of reach, no Ray
        print(f"evaluate.py: {e}", file=sys.stderr)
        raise SystemExit(2) from None
