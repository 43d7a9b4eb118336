"""``evaluate.py``'s command line: the :class:`~bookplace.evaluation.EvalConfig` fields as flags, ``--quick``,
and bad input as one line on stderr with exit code 2 (no traceback)."""

from __future__ import annotations

import argparse
import sys

from bookplace.commands.flags import add_dataclass_arguments, dataclass_values
from bookplace.evaluation import QUICK_METHODS, EvalConfig, InputError, evaluate

USAGE = """Benchmark sweep: methods × training sizes × a fixed seeded test set, beside the paper's Table I.

    python evaluate.py --quick --out runs/quick          # a few minutes on 2 cores
    python evaluate.py --methods knn_exact knn_mpcc --out runs/full   # 400 test instances
    python evaluate.py --methods knn_mpcc --learner-path runs/learners/knn_n3   # a trained artifact
    python evaluate.py --fidelity --jobs 2 --out runs/fidelity --readme README.md   # Table I, row by row

Writes into --out: results.jsonl (one record per method, data size and instance; a rerun resumes
where it stopped), summary.md and summary.csv (success as judged by the project's verifier with its
Wilson 95 % interval, beside the solver's own claim, times in ms, objective, trials, and the paper's
numbers), and figures as PNG and PDF. The methods are bookplace.available_policies().
"""


def parse_args(argv: list[str] | None = None) -> EvalConfig:
    """The sweep ``argv`` asks for (``--quick``: 20 instances, 100 training rows, the quick methods)."""
    parser = argparse.ArgumentParser(description=USAGE, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_dataclass_arguments(parser, EvalConfig)
    values = dataclass_values(parser.parse_args(argv), EvalConfig)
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
    except (InputError, DatasetMismatchError) as e:  # a bad input file: likewise
        print(f"evaluate.py: {e}", file=sys.stderr)
        raise SystemExit(2) from None
