"""Generator throughput, verify latency and the foundation's pass rates, on this machine.

    python benchmarks/foundation.py --n 1000

Prints one table; BENCHMARKS.md records its output with the machine and date.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import numpy as np
from tqdm import tqdm

from bookshelf_env import GeneratorConfig, verify
from bookshelf_env.generator import try_sample
from solvers.constructive import constructive_placement, gap_placement


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n", type=int, default=1000, help="instances to generate")
    parser.add_argument("--n-books", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--straight-accept-probability",
        type=float,
        default=None,
        help="override the all-straight acceptance probability (1.0 measures the natural share)",
    )
    args = parser.parse_args()
    cfg = GeneratorConfig(n_books=args.n_books)
    if args.straight_accept_probability is not None:
        cfg = dataclasses.replace(cfg, straight_accept_probability=args.straight_accept_probability)
    rng = np.random.default_rng(args.seed)

    instances, draws = [], 0
    start = time.perf_counter()
    with tqdm(total=args.n, desc="generate", unit="inst") as bar:
        while len(instances) < args.n:
            draws += 1
            inst = try_sample(rng, cfg)
            if inst is not None:
                instances.append(inst)
                bar.update()
    gen_s = time.perf_counter() - start

    verify_ms, before_ok, constructive_ok, gaps = [], 0, 0, 0
    for inst in tqdm(instances, desc="verify", unit="inst"):
        t0 = time.perf_counter()
        before_ok += verify(inst, inst.before_placement).success
        verify_ms.append((time.perf_counter() - t0) * 1e3)
        gaps += gap_placement(inst) is not None
        constructive_ok += verify(inst, constructive_placement(inst)).success
    straight = np.mean([np.all(np.abs(i.stored_poses[:, 2]) <= cfg.straight_tilt) for i in instances])

    n = len(instances)
    print(f"\nmachine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(
        f"N = {args.n_books}, {n} instances from seed {args.seed}, "
        f"straight_accept_probability = {cfg.straight_accept_probability}"
    )
    rows = [
        ("generator throughput (1 process)", f"{n / gen_s:.1f} instances/s"),
        ("draws accepted", f"{n}/{draws} = {n / draws:.1%}"),
        ("all-straight share of instances", f"{straight:.1%}"),
        (
            "verify latency median / p99 / max",
            "{:.2f} / {:.2f} / {:.2f} ms".format(*np.percentile(verify_ms, [50, 99, 100])),
        ),
        ("before-scene passes verify", f"{before_ok}/{n} = {before_ok / n:.2%}"),
        ("constructive baseline passes verify", f"{constructive_ok}/{n} = {constructive_ok / n:.2%}"),
        ("  of which gap placements (cost 0)", f"{gaps}/{n}"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"| {'measure':<{width}} | value |\n|{'-' * (width + 2)}|---|")
    for name, value in rows:
        print(f"| {name:<{width}} | {value} |")


if __name__ == "__main__":
    main()
