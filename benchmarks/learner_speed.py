"""Learner speed: KNN query time and CoCo inference time per instance, on a labelled dataset.

    python benchmarks/learner_speed.py --data runs/data/n3_mpcc \
        --coco runs/data/learners/coco_n3_5000 runs/data/learners/coco_small_n3_5000

Targets (issue 5): KNN query ≤ 0.2 ms, CoCo inference ≤ 1 ms per instance. The CoCo artifact is
trained with ``evaluate.py`` (or ``train.py fit``) beforehand; without ``--coco`` only KNN is timed.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from learners.dataset import load
from learners.knn import KNNConfig, KNNProposer


def _time_per_call(fn, queries: np.ndarray, repeat: int = 3) -> tuple[float, float]:
    """Median and p99 of per-call times in ms over the queries (best of ``repeat`` passes)."""
    best = None
    for _ in range(repeat):
        times = []
        for q in queries:
            t0 = time.perf_counter()
            fn(q)
            times.append((time.perf_counter() - t0) * 1e3)
        times = np.array(times)
        best = times if best is None or np.median(times) < np.median(best) else best
    return float(np.median(best)), float(np.percentile(best, 99))


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("runs/data/n3_mpcc"))
    parser.add_argument("--coco", type=Path, nargs="*", default=[], help="saved CoCo artifacts to time")
    parser.add_argument("--queries", type=int, default=500)
    args = parser.parse_args()
    train = load(args.data, allow_partial=True).solved()
    n = len(train.theta)
    rng = np.random.default_rng(0)
    queries = train.theta[rng.integers(0, n, args.queries)] + rng.normal(0, 1.0, (args.queries, 17))
    print(f"library: {n} solved instances from {args.data}; load average {os.getloadavg()[0]:.2f}")
    print("| learner | k | median ms | p99 ms |\n|---|---|---|---|")
    for search in ("auto", "kdtree"):
        for target, k in (("x", 3), ("binaries", 10)):
            knn = KNNProposer(KNNConfig(target=target, search=search)).fit(train)
            med, p99 = _time_per_call(lambda q, knn=knn, k=k: knn.propose(q, k), queries)
            print(f"| KNN ({target}, {knn.search_} search) | {k} | {med:.3f} | {p99:.3f} |")
    for path in args.coco:
        from learners.coco import CoCoProposer

        coco = CoCoProposer.load(path)
        med, p99 = _time_per_call(lambda q, coco=coco: coco.propose(q, 10), queries)
        name = f"CoCo ({coco.n_strategies} strategies, hidden {coco.config.hidden}, {coco.data_size_} rows)"
        print(f"| {name} | 10 | {med:.3f} | {p99:.3f} |")


if __name__ == "__main__":
    main()
