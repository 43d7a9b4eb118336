"""The evaluation library behind ``evaluate.py``: a sweep of methods × data sizes × seeded test
instances, its records (success judged by ``bookshelf_env.verify``), their identity (what a resumed
run may reuse), the best-known reference, and the tables and figures.

    from bookplace.evaluation import EvalConfig, evaluate
    records = evaluate(EvalConfig(methods=("constructive",), n_test=5, out=Path("runs/demo")))
"""

from bookplace.evaluation.config import QUICK_METHODS, EvalConfig
from bookplace.evaluation.identity import env_id, run_identity
from bookplace.evaluation.records import (
    InputError,
    load_done,
    record,
    reference_objectives,
    reference_records,
)
from bookplace.evaluation.sweep import evaluate, run
from bookplace.evaluation.testset import load_thetas, test_set

__all__ = [
    "QUICK_METHODS",
    "EvalConfig",
    "InputError",
    "env_id",
    "evaluate",
    "load_done",
    "load_thetas",
    "record",
    "reference_objectives",
    "reference_records",
    "run",
    "run_identity",
    "test_set",
]
