"""MPCC strategies side by side (issue 15): per MPCC method and strategy, on the same test instances.

For test seeds TEST_SEED_OFFSET + seed + i (the instances of ``evaluate.py``), every (method,
strategy) variant solves every instance, interleaved: per instance the variants run in a rotated
order, so slow phases of a loaded machine are shared fairly. Per variant it prints verified success
(``verify`` of the returned placement), the solver's claim, median / mean / p99 ms per query
including the final verify, and the per-query time split: proposal, solver backend (as the
backend reports it), Python around the solver (the rest of the solver calls), and verify (the
policy's and a cascade's verifications plus the final one). Ratios are against the variant with
strategy ``ipopt`` of the same method. It then prints the IPOPT iteration counts of solved and
failed single-candidate solves (the numbers behind an iteration cap), and the machine's load.

    PYTHONPATH=. python benchmarks/mpcc_strategies.py --n-test 60
    PYTHONPATH=. python benchmarks/mpcc_strategies.py --n-test 400 --data runs/data/n3_mpcc --size 1000
    PYTHONPATH=. python benchmarks/mpcc_strategies.py --n-test 60 --variants bc_mpcc:ipopt \
        bc_mpcc:uno_then_ipopt bc_mpcc:uno_rounds_then_ipopt_capped   # BC (fitted once, cached)
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bookplace import make_policy
from bookplace.commands.flags import add_dataclass_arguments, dataclass_values
from bookplace.policies.mpcc_strategies import MPCC_STRATEGIES
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, verify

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
    """Command-line arguments (each field is a flag of the same name)."""

    n_test: int = field(default=60, metadata={"help": "test instances (seeds TEST_SEED_OFFSET + seed + i)"})
    seed: int = field(default=0, metadata={"help": "first test seed offset, as evaluate.py --seed"})
    variants: tuple[str, ...] = field(
        default=VARIANTS, metadata={"help": "method:strategy pairs (strategies: see MPCC_STRATEGIES)"}
    )
    data: Path = field(
        default=Path("runs/data/n3_mpcc"), metadata={"help": "dataset (format 2) for the KNN methods"}
    )
    size: int = field(default=1000, metadata={"help": "solved training instances of data-driven methods"})
    out: str = field(default="", metadata={"help": "also write the table to this markdown file"})

    def __post_init__(self) -> None:
        for v in self.variants:
            method, _, strategy = v.partition(":")
            if strategy not in MPCC_STRATEGIES:
                raise ValueError(f"variant {v!r}: strategy must be one of {sorted(MPCC_STRATEGIES)}")


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()
    except OSError:
        return f"loadavg {os.getloadavg()}"


def build(args: Args) -> dict[str, object]:
    policies: dict[str, object] = {}
    learners: dict[str, object] = {}
    for v in args.variants:
        method, _, strategy = v.partition(":")
        learner = None
        if method.startswith(("knn", "bc")):
            if method not in learners:
                from bookplace import policy_spec
                from bookplace.policies.registry import resolve
                from learners.dataset import load

                data = load(args.data).solved(args.size)
                if len(data.theta) < args.size:
                    raise SystemExit(f"{args.data} has {len(data.theta)} solved rows, fewer than {args.size}")
                spec = policy_spec(method)
                if spec.cache is not None:  # slow to fit (BC): cached beside the data, as evaluate.py does
                    from bookplace import fitted_learner

                    path = args.data.parent / "learners" / f"{spec.cache}_n3_{args.size}"
                    learners[method] = fitted_learner(method, data, path, n_books=3)
                else:
                    learners[method] = resolve(spec.learner)().fit(data)
            learner = learners[method]
        policies[v] = make_policy(method, learner=learner, mpcc_strategy=strategy)
    return policies


def run(args: Args) -> str:
    load_before = _uptime()
    policies = build(args)
    cfg = GeneratorConfig(n_books=3)
    seeds = [TEST_SEED_OFFSET + args.seed + i for i in range(args.n_test)]
    names = list(policies)
    rec: dict[str, list[dict]] = {v: [] for v in names}
    iters: dict[str, list[tuple[int, bool]]] = {v: [] for v in names}
    warm = sample_instance(np.random.default_rng(0), cfg)  # a training seed, not a test one
    for v in names:  # builds every NLP (once per shelf) before the timing starts
        policies[v].solve(warm)
    start = time.perf_counter()
    for i, seed in enumerate(seeds):
        inst = sample_instance(np.random.default_rng(seed), cfg)
        for v in names[i % len(names) :] + names[: i % len(names)]:
            res = policies[v].solve(inst)
            t0 = time.perf_counter()
            ok = res.placement is not None and verify(inst, res.placement).success
            final_verify = time.perf_counter() - t0
            split = res.extras.get("time_split", {})
            rec[v].append(
                dict(
                    ok=ok,
                    claimed=res.found,
                    t=res.wall_time + final_verify,
                    proposal=split.get("proposal", 0.0),
                    backend=split.get("backend", res.solver_time),
                    python=split.get("solve", 0.0) - split.get("backend", 0.0),
                    verify=split.get("verify", 0.0) + final_verify,
                    trials=res.trials,
                )
            )
            if res.iterations is not None and res.trials == 1 and res.extras.get("attempts", 1) == 1:
                iters[v].append((res.iterations, ok))
    elapsed = time.perf_counter() - start
    load_after = _uptime()
    base = {}
    for v in names:
        method, _, strategy = v.partition(":")
        if strategy == "ipopt":
            base[method] = rec[v]
    head = (
        "| method | strategy | verified | claimed | median ms | mean ms | p99 ms | median × | mean × "
        "| proposal | backend | Python | verify | trials |"
    )
    lines = [head, "|" + "---|" * 14]
    for v in names:
        method, _, strategy = v.partition(":")
        r = rec[v]
        t = np.array([x["t"] for x in r]) * 1e3
        b = base.get(method)
        tb = np.array([x["t"] for x in b]) * 1e3 if b else None
        ratio_med = f"{np.median(tb) / np.median(t):.2f}" if tb is not None else "/"
        ratio_mean = f"{np.mean(tb) / np.mean(t):.2f}" if tb is not None else "/"

        def mean_ms(key: str, r: list[dict] = r) -> str:
            return f"{np.mean([x[key] for x in r]) * 1e3:.1f}"

        lines.append(
            f"| {method} | {strategy} | {sum(x['ok'] for x in r)}/{len(r)} | {sum(x['claimed'] for x in r)} "
            f"| {np.median(t):.1f} | {np.mean(t):.1f} | {np.percentile(t, 99):.1f} "
            f"| {ratio_med} | {ratio_mean} "
            f"| {mean_ms('proposal')} | {mean_ms('backend')} | {mean_ms('python')} | {mean_ms('verify')} "
            f"| {np.mean([x['trials'] for x in r]):.2f} |"
        )
    table = "\n".join(lines)
    notes = [
        "",
        "Times per query in ms, including the final verify; the split columns are means per query "
        "(backend = the backend's own wall time; Python = the rest of the solver calls). "
        "× = time of the same method with strategy ipopt / this time.",
        "",
        "IPOPT iterations of single-candidate IPOPT solves (returned result), solved vs not:",
    ]
    for v in names:
        solved = [n for n, ok in iters[v] if ok]
        failed = [n for n, ok in iters[v] if not ok]
        if v.endswith(":ipopt") and iters[v]:
            pct = (
                f"solved n={len(solved)} p50/p90/p99 {np.percentile(solved, [50, 90, 99]).round(0).tolist()}"
                f", max {max(solved)}"
                if solved
                else "no solved"
            )
            fail = f"failed n={len(failed)} mean {np.mean(failed):.0f}" if failed else "failed n=0"
            lines_it = f"- {v}: {pct}; {fail}"
            notes.append(lines_it)
    notes += [
        "",
        f"{args.n_test} instances × {len(names)} variants in {elapsed:.0f} s; {platform.machine()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}",
        f"load before: {load_before}",
        f"load after:  {load_after}",
        f"command: python {' '.join(sys.argv)}",
    ]
    return table + "\n".join(notes)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_dataclass_arguments(parser, Args)
    args = Args(**dataclass_values(parser.parse_args(argv), Args))
    text = run(args)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
