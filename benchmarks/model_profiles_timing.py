"""Time per query of the paper's and the physical rows, interleaved on the same instances (issue 14).

Each instance is solved by the paper-model policy and then the physical one, alternately first, so
machine load falls on both alike; prints median / p90 ms and the verified share per method and model.

    python benchmarks/model_profiles_timing.py --n-test 60 --size 1000
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bookplace import make_policy
from bookplace.collect import solved_training_set
from bookplace.policies.registry import fitted_learner
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, verify


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n-test", type=int, default=60)
    ap.add_argument("--size", type=int, default=1000, help="solved training instances of knn_mpcc")
    ap.add_argument(
        "--data", default="runs/data/n3_mpcc", help="the MPCC-labelled dataset (train.py generate)"
    )
    ap.add_argument("--methods", nargs="+", default=["mpcc_manual", "mpcc_constructive", "knn_mpcc"])
    a = ap.parse_args()
    insts = [
        sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i), GeneratorConfig())
        for i in range(a.n_test)
    ]
    for method in a.methods:
        learner = None
        if method.startswith("knn"):
            data = solved_training_set(a.data, a.size, 3, 1)
            learner = fitted_learner(method, data)
        pols = {m: make_policy(method, learner=learner, model=m) for m in ("paper", "physical")}
        times: dict[str, list[float]] = {m: [] for m in pols}
        ok = dict.fromkeys(pols, 0)
        for k, inst in enumerate(insts):
            for m in ("paper", "physical") if k % 2 == 0 else ("physical", "paper"):
                t = time.perf_counter()
                r = pols[m].solve(inst)
                times[m].append(time.perf_counter() - t)
                ok[m] += bool(r.placement is not None and verify(inst, r.placement).success)
        for m in pols:
            ms = np.array(times[m]) * 1e3
            print(
                f"| {method} | {m} | {a.n_test} | {np.median(ms):.0f} | {np.percentile(ms, 90):.0f} "
                f"| {100 * ok[m] / a.n_test:.1f}% |",
                flush=True,
            )


if __name__ == "__main__":
    main()
