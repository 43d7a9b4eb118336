"""Per-query time and verified success of named policies, interleaved on the same test instances.

Every policy answers every test instance in turn (instance by instance, policies in one order),
so a busy machine slows them alike and the ratios stay fair; the first call of each policy (which
builds its solvers) is not timed. A query's time is the policy's wall clock: proposal, every solve
and every verify it does to choose between candidates (``SolveResult.wall_time``, as in
evaluate.py), over every query, failures included. Success is ``verify``'s verdict on the answer;
"without the safety net" is success where no constructive fallback answered. Learners are fitted
on the first *size* solved rows of ``--data-dir/n3_mpcc``; slow ones (CoCo, BC) come from
evaluate.py's cache under ``--data-dir/learners`` when present. This is the suite behind the
current table's per-method rows.

    python benchmarks/run.py route --n-test 400 --data-dir runs/data
    python benchmarks/run.py route --n-test 400 --methods constructive:0 mpcc_manual:0 mpcc_constructive:0
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, spread, suite

from bookplace import fitted_learner, make_policy, policy_spec
from bookplace.policies.registry import learner_cache
from bookshelf_env import TEST_SEED_OFFSET, sample_instance, verify
from learners.dataset import load

METHODS = (
    "mpcc_manual:0",
    "knn_mpcc:1000",
    "knn_exact:100",
    "knn_exact:1000",
    "knn_exact:5000",
    "knn_miqp_exact:1000",
    "coco_miqp_exact:1000",
)


@dataclass(frozen=True)
class Args:
    n_test: int = field(default=400, metadata={"help": "test instances (seeds TEST_SEED_OFFSET + i)"})
    data_dir: Path = field(default=Path("runs/data"), metadata={"help": "evaluate.py's data directory"})
    methods: tuple[str, ...] = field(
        default=METHODS, metadata={"help": "policy:size pairs, timed in this order"}
    )

    def __post_init__(self) -> None:
        if self.n_test < 1:
            raise ValueError(f"route needs n_test >= 1, got {self.n_test}")
        for m in self.methods:
            name, _, size = m.partition(":")
            if not size.isdigit():
                raise ValueError(f"route --methods takes policy:size pairs (size 0 without data), got {m!r}")


def _policy(name: str, size: int, data_dir: Path):
    spec = policy_spec(name)
    if not spec.needs_data:
        return make_policy(name)

    def data():
        return load(data_dir / "n3_mpcc", allow_partial=True).solved(size)

    path = learner_cache(name, data_dir / "learners", 3, size)
    return make_policy(name, learner=fitted_learner(name, data, path, refit_legacy=True))


@suite("route", Args)
def run(args: Args) -> list[Row]:
    """Per policy and data size: verified, without the safety net, and ms per query over all queries."""
    pairs = [(m.partition(":")[0], int(m.partition(":")[2])) for m in args.methods]
    policies = {p: _policy(*p, args.data_dir) for p in pairs}
    instances = [sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i)) for i in range(args.n_test)]
    for policy in policies.values():  # first calls build the solvers: not timed
        policy.solve(instances[0])
    times: dict[tuple[str, int], list[float]] = {p: [] for p in pairs}
    ok = dict.fromkeys(pairs, 0)
    bare = dict.fromkeys(pairs, 0)
    for inst in instances:
        for p, policy in policies.items():
            r = policy.solve(inst)
            times[p].append(r.wall_time * 1e3)
            good = r.placement is not None and verify(inst, r.placement).success
            ok[p] += good
            bare[p] += good and not r.extras.get("fallback_used", False)
    ref = np.median(times[pairs[0]])
    rows: list[Row] = []
    for p in pairs:
        q = {"method": p[0], "data": p[1]}
        rows += [
            share("verified", ok[p], args.n_test, **q),
            share("verified_without_safety_net", bare[p], args.n_test, **q),
            *spread(times[p], "ms", **q, over="every query"),
            Row(
                "speedup_median",
                float(ref / np.median(times[p])),
                "x",
                {**q, "over": f"{pairs[0][0]}:{pairs[0][1]}"},
            ),
        ]
    return rows
