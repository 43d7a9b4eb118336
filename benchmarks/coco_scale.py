"""CoCo at growing data sizes: training time and inference time per query (issue 18).

    python benchmarks/coco_scale.py --data runs/data/n3_best --sizes 100 1000 5000 15000 30000 \\
        --learner coco_exact_learner

For each size, the first *size* solved rows of ``--data`` train the named learner of
:mod:`bookplace.policies.pipelines` (``coco_exact_learner``: coco_miqp_exact's 1000-unit network over the 18
mode bits; ``coco_learner``: the paper's 10 000-unit network over every bit), timed as a whole and
per epoch; then ``propose(θ, k)`` is timed on held-out Θ (training seeds never exceed the data, the
queries are the first test instances). Target: inference ≤ 1 ms per query. ``--save DIR`` keeps each
network (``DIR/<learner>_<size>``) for ``evaluate.py --learner-path``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from bookplace.policies.registry import resolve
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance
from learners.dataset import load


def query_times(learner, thetas: np.ndarray, k: int, repeat: int = 3) -> tuple[float, float]:
    """Median and p99 ms per ``propose`` call (the best of ``repeat`` passes by median)."""
    best: np.ndarray | None = None
    for _ in range(repeat):
        times = np.empty(len(thetas))
        for i, theta in enumerate(thetas):
            t0 = time.perf_counter()
            learner.propose(theta, k)
            times[i] = (time.perf_counter() - t0) * 1e3
        if best is None or np.median(times) < np.median(best):
            best = times
    assert best is not None
    return float(np.median(best)), float(np.percentile(best, 99))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("runs/data/n3_best"))
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 5000])
    ap.add_argument("--learner", default="coco_exact_learner", help="a learner factory of the pipelines")
    ap.add_argument("--k", type=int, default=20, help="candidates per query (coco_miqp_exact ranks 20)")
    ap.add_argument("--queries", type=int, default=400)
    ap.add_argument("--save", type=Path, default=None)
    a = ap.parse_args()
    data = load(a.data, allow_partial=True)
    n_books = int(data.meta["spec"]["n_books"])
    config = GeneratorConfig(n_books=n_books)
    thetas = np.array(
        [sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i), config).theta for i in range(a.queries)]
    )
    print(f"{a.data}: {int(data['success'].sum())} solved rows; load average {os.getloadavg()[0]:.2f}")
    print("| learner | rows | classes | epochs | train s | s per epoch | median ms per query | p99 ms |")
    print("|---|---|---|---|---|---|---|---|")
    for size in a.sizes:
        train = data.solved(size)
        if len(train.theta) < size:
            print(f"| {a.learner} | {size} | only {len(train.theta)} solved rows: skipped |")
            continue
        learner = resolve(f"bookplace.policies.pipelines:{a.learner}")()
        t0 = time.perf_counter()
        learner.fit(train)
        seconds = time.perf_counter() - t0
        epochs = len(learner.history_)
        med, p99 = query_times(learner, thetas, a.k)
        print(
            f"| {a.learner} | {size} | {learner.n_strategies} | {epochs} | {seconds:.0f} "
            f"| {seconds / max(epochs, 1):.1f} | {med:.3f} | {p99:.3f} |",
            flush=True,
        )
        if a.save is not None:
            learner.save(a.save / f"{a.learner}_{size}")


if __name__ == "__main__":
    main()
