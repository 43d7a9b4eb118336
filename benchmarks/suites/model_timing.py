"""Time per query of the paper's and the physical rows, interleaved on the same instances (issue 14).

Each test instance is solved by the paper-model policy and then the physical one, alternately
first, so machine load falls on both alike. Per method and model: median / p90 ms and the
verified share. ``knn_*`` methods are fitted on ``--size`` solved rows of ``--data``.

    python benchmarks/run.py model_timing --n-test 60 --size 1000
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookplace import make_policy
from bookplace.collect import solved_training_set
from bookplace.policies.registry import fitted_learner
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, verify

MODELS = ("paper", "physical")


@dataclass(frozen=True)
class Args:
    n_test: int = field(default=60, metadata={"help": "test instances"})
    size: int = field(default=1000, metadata={"help": "solved training instances of the knn methods"})
    data: Path = field(default=Path("runs/data/n3_mpcc"), metadata={"help": "the MPCC-labelled dataset"})
    methods: tuple[str, ...] = field(
        default=("mpcc_manual", "mpcc_constructive", "knn_mpcc"), metadata={"help": "policies to time"}
    )

    def __post_init__(self) -> None:
        if self.n_test < 1 or self.size < 1:
            raise ValueError(f"model_timing needs n_test, size >= 1, got {self.n_test}, {self.size}")


@suite("model_timing", Args)
def run(args: Args) -> list[Row]:
    """Per method and model: median and p90 ms per query and the verified share."""
    insts = [
        sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i), GeneratorConfig())
        for i in range(args.n_test)
    ]
    rows: list[Row] = []
    for method in args.methods:
        learner = None
        if method.startswith("knn"):
            learner = fitted_learner(method, solved_training_set(args.data, args.size, 3, 1))
        pols = {m: make_policy(method, learner=learner, model=m) for m in MODELS}
        times: dict[str, list[float]] = {m: [] for m in MODELS}
        ok = dict.fromkeys(MODELS, 0)
        for k, inst in enumerate(insts):
            for m in MODELS if k % 2 == 0 else MODELS[::-1]:
                t = time.perf_counter()
                r = pols[m].solve(inst)
                times[m].append((time.perf_counter() - t) * 1e3)
                ok[m] += bool(r.placement is not None and verify(inst, r.placement).success)
        for m in MODELS:
            p = {"method": method, "model": m, "data": args.size if learner is not None else 0}
            rows += [
                Row("median", float(np.median(times[m])), "ms", p),
                Row("p90", float(np.percentile(times[m], 90)), "ms", p),
                share("verified", ok[m], args.n_test, **p),
            ]
    return rows
