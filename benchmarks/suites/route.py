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
    python benchmarks/run.py route --methods knn_exact:1000 coco_miqp_exact:1000:head_bits=3,n_solutions=5

A method is ``policy:size``, optionally ``:key=value,...``: options of its factory (ints, floats,
true/false), so a setting can be timed beside the default in the same run. Beside the times: the
mean objective of the verified answers (verify's, px²), so a faster setting's cost is in view. A
setting's rows name it ``policy[key=value,...]``.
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
            parse_method(m)


def _value(text: str) -> int | float | bool:
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        return float(text)


def parse_method(spec: str) -> tuple[str, int, dict[str, int | float | bool]]:
    """``policy:size[:key=value,...]`` → (policy, size, options)."""
    name, _, rest = spec.partition(":")
    size, _, opts = rest.partition(":")
    if not size.isdigit():
        raise ValueError(
            f"route --methods takes policy:size[:key=value,...] (size 0 without data), got {spec!r}"
        )
    options: dict[str, int | float | bool] = {}
    for item in filter(None, opts.split(",")):
        key, eq, value = item.partition("=")
        try:
            if not key or not eq:
                raise ValueError
            options[key] = _value(value)
        except ValueError:
            raise ValueError(
                f"route --methods: an option is key=value, the value a number or true/false, got {item!r}"
            ) from None
    return name, int(size), options


def _policy(name: str, size: int, data_dir: Path, options: dict):
    spec = policy_spec(name)
    if not spec.needs_data:
        return make_policy(name, **options)

    def data():
        return load(data_dir / "n3_mpcc", allow_partial=True).solved(size)

    path = learner_cache(name, data_dir / "learners", 3, size)
    return make_policy(name, learner=fitted_learner(name, data, path, refit_legacy=True), **options)


@suite("route", Args)
def run(args: Args) -> list[Row]:
    """Per policy and data size: verified, without the safety net, and ms per query over all queries."""
    parsed = {m: parse_method(m) for m in args.methods}
    pairs = list(args.methods)
    policies = {m: _policy(*parsed[m][:2], args.data_dir, parsed[m][2]) for m in pairs}
    instances = [sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i)) for i in range(args.n_test)]
    for policy in policies.values():  # first calls build the solvers: not timed
        policy.solve(instances[0])
    times: dict[str, list[float]] = {p: [] for p in pairs}
    objectives: dict[str, list[float]] = {p: [] for p in pairs}
    ok = dict.fromkeys(pairs, 0)
    bare = dict.fromkeys(pairs, 0)
    for inst in instances:
        for p, policy in policies.items():
            r = policy.solve(inst)
            times[p].append(r.wall_time * 1e3)
            verdict = verify(inst, r.placement) if r.placement is not None else None
            good = verdict is not None and verdict.success
            if good:
                objectives[p].append(verdict.objective)
            ok[p] += good
            bare[p] += good and not r.extras.get("fallback_used", False)
    ref = np.median(times[pairs[0]])
    rows: list[Row] = []
    for p in pairs:
        name, size, options = parsed[p]
        setting = ",".join(f"{k}={v}" for k, v in options.items())
        # a non-default setting is its own method name, so it never stands in for the default's figures
        q = {"method": f"{name}[{setting}]" if options else name, "data": size}
        rows += [
            share("verified", ok[p], args.n_test, **q),
            share("verified_without_safety_net", bare[p], args.n_test, **q),
            *spread(times[p], "ms", **q, over="every query"),
            Row(
                "speedup_median",
                float(ref / np.median(times[p])),
                "x",
                {**q, "over": pairs[0]},
            ),
            Row(
                "objective_mean",
                float(np.mean(objectives[p])) if objectives[p] else float("nan"),
                "px²",
                {**q, "over": "verified queries"},
            ),
        ]
    return rows
