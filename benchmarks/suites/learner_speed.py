"""Learner speed: KNN query time and the inference time of saved CoCo networks, per query.

KNN (continuous x with k = 3, binaries with k = 10; brute-force "auto" search and the k-d tree)
is fitted on the solved rows of ``--data``; each ``--coco`` artifact (trained beforehand with
``train.py fit`` or by ``evaluate.py``) is loaded. Queries are training Θ plus N(0, 1) noise;
median and p99 ms per ``propose`` call, the best of 3 passes. Targets (issue 5): KNN ≤ 0.2 ms,
CoCo ≤ 1 ms per query.

    python benchmarks/run.py learner_speed --data runs/data/n3_mpcc \\
        --coco runs/data/learners/coco_n3_5000 runs/data/learners/coco_small_n3_5000
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, best_of, suite

from learners.dataset import load
from learners.knn import KNNConfig, KNNProposer


@dataclass(frozen=True)
class Args:
    data: Path = field(default=Path("runs/data/n3_mpcc"), metadata={"help": "a labelled dataset"})
    coco: tuple[Path, ...] = field(default=(), metadata={"help": "saved CoCo artifacts to time"})
    queries: int = field(default=500, metadata={"help": "queries per learner"})

    def __post_init__(self) -> None:
        if self.queries < 1:
            raise ValueError(f"learner_speed needs queries >= 1, got {self.queries}")


def _rows(times: list[float], **params: object) -> list[Row]:
    return [
        Row("median", float(np.median(times)), "ms", params),
        Row("p99", float(np.percentile(times, 99)), "ms", params),
    ]


@suite("learner_speed", Args)
def run(args: Args) -> list[Row]:
    """Median and p99 ms per propose call of KNN (two searches, two targets) and of CoCo artifacts."""
    train = load(args.data, allow_partial=True).solved()
    n = len(train.theta)
    rng = np.random.default_rng(0)
    queries = train.theta[rng.integers(0, n, args.queries)] + rng.normal(
        0, 1.0, (args.queries, train.theta.shape[1])
    )
    rows = [Row("library_rows", n, "", {"data": str(args.data)})]
    for search in ("auto", "kdtree"):
        for target, k in (("x", 3), ("binaries", 10)):
            knn = KNNProposer(KNNConfig(target=target, search=search)).fit(train)
            times = best_of(lambda q, knn=knn, k=k: knn.propose(q, k), queries)
            rows += _rows(times, learner="knn", target=target, search=knn.search_, k=k, rows=n)
    for path in args.coco:
        from learners.coco import CoCoProposer

        coco = CoCoProposer.load(path)
        times = best_of(lambda q, coco=coco: coco.propose(q, 10), queries)
        rows += _rows(
            times,
            learner="coco",
            artifact=str(path),
            strategies=coco.n_strategies,
            hidden=coco.config.hidden,
            rows=coco.data_size_,
            k=10,
        )
    return rows
