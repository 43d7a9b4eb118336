"""CoCo at growing data sizes: training time and inference time per query (issue 18).

For each size, the first *size* solved rows of ``--data`` train the named learner factory of
:mod:`bookplace.policies.pipelines` (``coco_exact_learner``: coco_miqp_exact's 1000-unit network
over the 18 mode bits; ``coco_learner``: the paper's 10 000-unit network over every bit), timed as
a whole and per epoch; then ``propose(θ, k)`` is timed on the first ``--queries`` test instances
(median / p99 ms, the best of 3 passes). Target: inference ≤ 1 ms per query. ``--save DIR`` keeps
each network (``DIR/<learner>_<size>``) for ``evaluate.py --learner-path``.

    python benchmarks/run.py coco_scale --data runs/data/n3_best --sizes 100 1000 5000 15000 30000
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, best_of, suite

from bookplace.policies.registry import resolve
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance
from learners.dataset import load


@dataclass(frozen=True)
class Args:
    data: Path = field(default=Path("runs/data/n3_best"), metadata={"help": "a labelled dataset"})
    sizes: tuple[int, ...] = field(default=(100, 1000, 5000), metadata={"help": "training rows"})
    learner: str = field(
        default="coco_exact_learner", metadata={"help": "a learner factory of the pipelines"}
    )
    k: int = field(default=20, metadata={"help": "candidates per query (coco_miqp_exact ranks 20)"})
    queries: int = field(default=400, metadata={"help": "test instances queried"})
    save: Path | None = field(default=None, metadata={"help": "keep each network under this folder"})

    def __post_init__(self) -> None:
        if min(self.sizes, default=0) < 1 or self.k < 1 or self.queries < 1:
            raise ValueError(
                f"coco_scale needs sizes, k and queries >= 1, got {self.sizes}, {self.k}, {self.queries}"
            )


@suite("coco_scale", Args)
def run(args: Args) -> list[Row]:
    """Per training size: classes, epochs, training seconds and inference ms per query."""
    data = load(args.data, allow_partial=True)
    config = GeneratorConfig(n_books=int(data.meta["spec"]["n_books"]))
    thetas = [
        sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i), config).theta
        for i in range(args.queries)
    ]
    rows = [Row("solved_rows", int(data["success"].sum()), "", {"data": str(args.data)})]
    for size in args.sizes:
        train = data.solved(size)
        p = {"learner": args.learner, "rows": size}
        if len(train.theta) < size:
            rows.append(Row("skipped", len(train.theta), "solved rows", p))
            continue
        learner = resolve(f"bookplace.policies.pipelines:{args.learner}")()
        t0 = time.perf_counter()
        learner.fit(train)
        seconds = time.perf_counter() - t0
        epochs = len(learner.history_)
        times = best_of(lambda theta, learner=learner: learner.propose(theta, args.k), thetas)
        rows += [
            Row("classes", learner.n_strategies, "", p),
            Row("epochs", epochs, "", p),
            Row("train", seconds, "s", p),
            Row("train_per_epoch", seconds / max(epochs, 1), "s", p),
            Row("inference_median", float(np.median(times)), "ms", {**p, "k": args.k}),
            Row("inference_p99", float(np.percentile(times, 99)), "ms", {**p, "k": args.k}),
        ]
        if args.save is not None:
            learner.save(args.save / f"{args.learner}_{size}")
    return rows
