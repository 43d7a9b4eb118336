"""Outside the training distribution: every method on each named test distribution, trained on the
paper's (issue 32).

``bookplace.evaluation.evaluate`` runs the methods with ``test_distribution`` = ``--distributions``
into ``--folder/<name>`` (a rerun resumes; records are reused by identity), trained on the first
``--size`` rows of the paper's distribution (``--label``). Rows per (method, distribution): verified
and the safety net's share (with their counts), the median and p99 ms over every query, and the mean
gap of verified answers to the distribution's best known (:mod:`bookplace.evaluation.shift`: the
shipped reference on the paper's test set, the best of the run on a shifted one, so a labeller from
several starts among ``--methods``, ``best_of_starts``, makes the gap mean the same there).

    python benchmarks/run.py shift --out benchmarks/results/shift-2026-12-23.jsonl
    python benchmarks/run.py shift --label mpcc --folder runs/shift_mpcc --reference runs/shift \
        --out benchmarks/results/shift-mpcc-2026-12-23.jsonl

``--reference`` names earlier ``--folder``s (as evaluate.py's ``--reference``, each distribution's
subfolder): their verified answers on the same instances lower the best known, so a run on other
labels measures its gap to the same best known as the run it is compared with.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from harness import Row, share, suite

from bookplace.evaluation import EvalConfig, evaluate
from bookplace.evaluation.shift import shift_references, shift_rows
from bookshelf_env.distributions import DISTRIBUTIONS, test_distribution

METHODS = (
    "constructive",
    "knn_exact",
    "knn_exact_cheapest",
    "knn_exact_diverse",
    "knn_exact_diverse_ranked",
    "knn_miqp_exact",
    "coco_miqp_exact",
    "best_of_starts",
)


@dataclass(frozen=True)
class Args:
    distributions: tuple[str, ...] = field(
        default=tuple(DISTRIBUTIONS), metadata={"help": "test distributions (bookshelf_env.distributions)"}
    )
    methods: tuple[str, ...] = field(default=METHODS, metadata={"help": "policy ids"})
    size: int = field(default=1000, metadata={"help": "training rows of the paper's distribution"})
    label: str = field(default="best", metadata={"help": "training labels: mpcc or best"})
    n_test: int = field(default=400, metadata={"help": "test instances per distribution"})
    n_books: int = field(default=3, metadata={"help": "stored books N"})
    jobs: int = field(default=1, metadata={"help": "worker processes"})
    folder: Path = field(default=Path("runs/shift"), metadata={"help": "evaluate.py --out"})
    data_dir: Path = field(default=Path("runs/data"), metadata={"help": "cache of data and learners"})
    reference: tuple[Path, ...] = field(
        default=(), metadata={"help": "earlier --folder runs whose answers lower each best known"}
    )

    def __post_init__(self) -> None:
        if len(self.distributions) < 2:
            raise ValueError(f"shift --distributions needs two or more names, got {self.distributions}")


@suite("shift", Args)
def run(args: Args) -> list[Row]:
    """Per (method, distribution): verified, safety-net share, median / p99 ms, gap to best known."""
    config = EvalConfig(
        out=args.folder,
        methods=args.methods,
        sizes=(args.size,),
        n_test=args.n_test,
        n_books=args.n_books,
        label=args.label,
        jobs=args.jobs,
        data_dir=args.data_dir,
        pictures=0,
        test_distribution=args.distributions,
        reference=tuple(Path(f) / d for f in args.reference for d in args.distributions),
    )
    records = evaluate(config)
    runs = {d: [r for r in records if r["distribution"].split("@")[0] == d] for d in args.distributions}
    rows: list[Row] = []
    for r in shift_rows(runs, args.n_books, shift_references(config.reference, runs)):
        p = {
            "method": r["method"],
            "data": r["data_size"],
            "distribution": test_distribution(r["distribution"]).id,
        }
        n = r["n"]
        rows += [
            share("verified", round(r["verified_success"] * n), n, **p),
            share("safety_net", round(r["fallback_used"] * n), n, **p),
            Row("median", r["median_time_ms"], "ms", {**p, "over": "every query"}),
            Row("p99", r["p99_time_ms"], "ms", {**p, "over": "every query"}),
            Row("gap", 100.0 * r["avg_gap"], "%", {**p, "to": r["gap_reference"]}),
        ]
    return rows
