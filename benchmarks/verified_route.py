"""Per-query time of the verified routes beside the MPCC routes, interleaved on the same instances.

    python benchmarks/verified_route.py --n-test 400 --data-dir runs/data

Every policy answers every test instance in turn (instance by instance, policies in one order),
so a busy machine slows them alike and the ratios stay fair; the load average is printed with
the figures. A query's time is the policy's wall clock: proposal, every solve and every verify it
does to choose between candidates (``SolveResult.wall_time``, as in evaluate.py). Success is
``verify``'s verdict on the answer; "bare" is success without the constructive safety net.
Learners are fitted on the first *size* solved rows of ``--data-dir/n3_mpcc``; slow ones (CoCo)
come from evaluate.py's cache under ``--data-dir/learners`` when present.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bookplace import fitted_learner, make_policy, policy_spec  # noqa: E402
from bookplace.commands.flags import add_dataclass_arguments, dataclass_values  # noqa: E402
from bookplace.policies.registry import learner_cache  # noqa: E402
from bookshelf_env import TEST_SEED_OFFSET, sample_instance, verify  # noqa: E402


@dataclass(frozen=True)
class Args:
    """Arguments of benchmarks/verified_route.py."""

    n_test: int = field(default=400, metadata={"help": "test instances (seeds TEST_SEED_OFFSET + i)"})
    data_dir: Path = field(default=Path("runs/data"), metadata={"help": "evaluate.py's data directory"})
    methods: tuple[str, ...] = field(
        default=(
            "mpcc_manual:0",
            "knn_mpcc:1000",
            "knn_exact:100",
            "knn_exact:1000",
            "knn_exact:5000",
            "knn_miqp_exact:1000",
            "coco_miqp_exact:1000",
        ),
        metadata={"help": "policy:size pairs, timed in this order on every instance"},
    )


def _policy(name: str, size: int, data_dir: Path):
    spec = policy_spec(name)
    if not spec.needs_data:
        return make_policy(name)
    from learners.dataset import load

    def data():
        return load(data_dir / "n3_mpcc", allow_partial=True).solved(size)

    path = learner_cache(name, data_dir / "learners", 3, size)
    return make_policy(name, learner=fitted_learner(name, data, path, refit_legacy=True))


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_dataclass_arguments(parser, Args)
    args = Args(**dataclass_values(parser.parse_args(argv), Args))
    pairs = [(m.split(":")[0], int(m.split(":")[1])) for m in args.methods]
    policies = {p: _policy(*p, args.data_dir) for p in pairs}
    instances = [sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i)) for i in range(args.n_test)]
    for policy in policies.values():  # first calls build the solvers: not timed
        policy.solve(instances[0])
    times = {p: [] for p in pairs}
    ok = {p: 0 for p in pairs}
    bare = {p: 0 for p in pairs}
    load_before = os.getloadavg()[0]
    start = time.perf_counter()
    for inst in instances:
        for p, policy in policies.items():
            r = policy.solve(inst)
            times[p].append(r.wall_time * 1e3)
            good = r.placement is not None and verify(inst, r.placement).success
            ok[p] += good
            bare[p] += good and not r.extras.get("fallback_used", False)
    elapsed = time.perf_counter() - start
    load_after = os.getloadavg()[0]
    ref = np.median(times[pairs[0]])
    print(
        f"{args.n_test} instances, {elapsed:.0f} s, load average {load_before:.2f} → {load_after:.2f}, "
        f"{os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n"
    )
    print(
        "| method | data | verified | without the safety net | median ms | p90 ms | p99 ms | mean ms "
        f"| {pairs[0][0]} median / median |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for p in pairs:
        t = np.array(times[p])
        shares = f"{ok[p] / args.n_test:.2%} | {bare[p] / args.n_test:.2%}"
        spread = (
            f"{np.median(t):.1f} | {np.percentile(t, 90):.1f} | {np.percentile(t, 99):.1f} | {t.mean():.1f}"
        )
        print(f"| {p[0]} | {p[1]} | {shares} | {spread} | {ref / np.median(t):.1f}× |")


if __name__ == "__main__":
    main()
