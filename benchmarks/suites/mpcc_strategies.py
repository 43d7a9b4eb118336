"""MPCC strategies side by side (issue 15): per MPCC method and strategy, on the same test instances.

For test seeds TEST_SEED_OFFSET + seed + i (evaluate.py's instances), every (method, strategy)
variant solves every instance, interleaved: per instance the variants run in a rotated order, so
slow phases of a loaded machine are shared fairly; every NLP is built on a training seed first.
Per variant: verified success (``verify`` of the returned placement), the solver's claim, median /
mean / p99 ms per query including the final verify, the mean time split per query (proposal,
solver backend as the backend reports it, Python around the solver, verify), trials, the ratio to
the same method's ``ipopt`` variant, and IPOPT's iteration counts of solved and failed
single-candidate solves (the numbers behind an iteration cap). KNN and BC methods are fitted on
the first ``--size`` solved rows of ``--data`` (BC cached beside the data, as evaluate.py does).

    python benchmarks/run.py mpcc_strategies --n-test 60
    python benchmarks/run.py mpcc_strategies --n-test 400 --data runs/data/n3_mpcc --size 1000
    python benchmarks/run.py mpcc_strategies --n-test 60 --variants bc_mpcc:ipopt bc_mpcc:uno_then_ipopt
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookplace import fitted_learner, make_policy, policy_spec
from bookplace.policies.mpcc_strategies import MPCC_STRATEGIES
from bookplace.policies.registry import resolve
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, verify
from learners.dataset import load

VARIANTS = (
    "mpcc_manual:ipopt",
    "mpcc_manual:uno_then_ipopt",
    "mpcc_manual:uno_then_ipopt_capped",
    "mpcc_constructive:ipopt",
    "mpcc_constructive:uno",
    "mpcc_constructive:uno_then_ipopt",
    "mpcc_constructive:uno_then_ipopt_status",
    "mpcc_constructive:uno_then_ipopt_capped",
    "knn_mpcc:ipopt",
    "knn_mpcc:uno_then_ipopt",
    "knn_mpcc:uno_rounds_then_ipopt_capped",
    "knn_mpcc_fast:ipopt",
    "knn_mpcc_fast:uno_then_ipopt",
    "knn_mpcc_fast:uno_then_ipopt_capped",
    "knn_mpcc_fast:uno_rounds_then_ipopt",
    "knn_mpcc_fast:uno_rounds_then_ipopt_capped",
)


@dataclass(frozen=True)
class Args:
    n_test: int = field(default=60, metadata={"help": "test instances (seeds TEST_SEED_OFFSET + seed + i)"})
    seed: int = field(default=0, metadata={"help": "first test seed offset, as evaluate.py --seed"})
    variants: tuple[str, ...] = field(default=VARIANTS, metadata={"help": "method:strategy pairs"})
    data: Path = field(
        default=Path("runs/data/n3_mpcc"), metadata={"help": "dataset for the KNN and BC methods"}
    )
    size: int = field(default=1000, metadata={"help": "solved training instances of data-driven methods"})

    def __post_init__(self) -> None:
        if self.n_test < 1:
            raise ValueError(f"mpcc_strategies needs n_test >= 1, got {self.n_test}")
        for v in self.variants:
            if v.partition(":")[2] not in MPCC_STRATEGIES:
                raise ValueError(f"variant {v!r}: the strategy must be one of {sorted(MPCC_STRATEGIES)}")


def build(args: Args) -> dict[str, object]:
    """One policy per variant; a data-driven method's learner is fitted once and shared."""
    policies: dict[str, object] = {}
    learners: dict[str, object] = {}
    for v in args.variants:
        method, _, strategy = v.partition(":")
        learner = None
        if method.startswith(("knn", "bc")):
            if method not in learners:
                data = load(args.data).solved(args.size)
                if len(data.theta) < args.size:
                    raise SystemExit(f"{args.data} has {len(data.theta)} solved rows, fewer than {args.size}")
                spec = policy_spec(method)
                if spec.cache is not None:  # slow to fit (BC): cached beside the data, as evaluate.py does
                    path = args.data.parent / "learners" / f"{spec.cache}_n3_{args.size}"
                    learners[method] = fitted_learner(method, data, path, n_books=3)
                else:
                    learners[method] = resolve(spec.learner)().fit(data)
            learner = learners[method]
        policies[v] = make_policy(method, learner=learner, mpcc_strategy=strategy)
    return policies


@suite("mpcc_strategies", Args)
def run(args: Args) -> list[Row]:
    """Per method:strategy, interleaved: verified, claimed, times and their split, ratios to ipopt."""
    policies = build(args)
    cfg = GeneratorConfig(n_books=3)
    names = list(policies)
    rec: dict[str, list[dict]] = {v: [] for v in names}
    iters: dict[str, list[tuple[int, bool]]] = {v: [] for v in names}
    warm = sample_instance(np.random.default_rng(0), cfg)  # a training seed, not a test one
    for v in names:  # builds every NLP (once per shelf) before the timing starts
        policies[v].solve(warm)
    for i in range(args.n_test):
        inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET + args.seed + i), cfg)
        for v in names[i % len(names) :] + names[: i % len(names)]:
            res = policies[v].solve(inst)
            t0 = time.perf_counter()
            ok = res.placement is not None and verify(inst, res.placement).success
            final_verify = time.perf_counter() - t0
            split = res.extras.get("time_split", {})
            rec[v].append(
                {
                    "ok": ok,
                    "claimed": res.found,
                    "t": res.wall_time + final_verify,
                    "proposal": split.get("proposal", 0.0),
                    "backend": split.get("backend", res.solver_time),
                    "python": split.get("solve", 0.0) - split.get("backend", 0.0),
                    "verify": split.get("verify", 0.0) + final_verify,
                    "trials": res.trials,
                }
            )
            if res.iterations is not None and res.trials == 1 and res.extras.get("attempts", 1) == 1:
                iters[v].append((res.iterations, ok))
    base = {v.partition(":")[0]: rec[v] for v in names if v.partition(":")[2] == "ipopt"}
    rows: list[Row] = []
    for v in names:
        method, _, strategy = v.partition(":")
        r, p = rec[v], {"method": method, "strategy": strategy}
        t = np.array([x["t"] for x in r]) * 1e3
        rows += [
            share("verified", sum(x["ok"] for x in r), len(r), **p),
            share("claimed", sum(x["claimed"] for x in r), len(r), **p),
            Row("median", float(np.median(t)), "ms", p),
            Row("mean", float(np.mean(t)), "ms", p),
            Row("p99", float(np.percentile(t, 99)), "ms", p),
            Row("trials", float(np.mean([x["trials"] for x in r])), "", p),
            *(
                Row(f"split_{k}", float(np.mean([x[k] for x in r])) * 1e3, "ms", p)
                for k in ("proposal", "backend", "python", "verify")
            ),
        ]
        if method in base:
            tb = np.array([x["t"] for x in base[method]]) * 1e3
            rows += [
                Row("speedup_median", float(np.median(tb) / np.median(t)), "x", {**p, "over": "ipopt"}),
                Row("speedup_mean", float(np.mean(tb) / np.mean(t)), "x", {**p, "over": "ipopt"}),
            ]
        if strategy == "ipopt" and iters[v]:
            solved = [n for n, ok in iters[v] if ok]
            failed = [n for n, ok in iters[v] if not ok]
            q = {**p, "what": "IPOPT iterations of verified single-candidate solves"}
            for pct in (50, 90, 99):
                rows.append(
                    Row(f"iterations_p{pct}", float(np.percentile(solved, pct)) if solved else None, "", q)
                )
            rows += [
                Row("iterations_max", max(solved) if solved else None, "", q),
                Row(
                    "iterations_failed_mean",
                    float(np.mean(failed)) if failed else None,
                    "",
                    {**p, "failed": len(failed)},
                ),
            ]
    return rows
