"""Env throughput: episodes (= reset + step) per second, single env and ``BookPlaceVec-v0``.

Rows: a single env (reset only, reset + step), then ``BookPlaceVec-v0`` sync and async at n = 1, 2, 4
(same-step autoreset: one vector step is n whole episodes), each without and with an instance
pool, for two workloads of random actions (``action_space.sample()``): the absolute mode, as in
the issue's measurement (almost every placement fails its geometry, so physics rarely runs), and
the residual mode with the improvement reward, what the baseline trains on (almost every
placement verifies, so the stability test runs on each). Each row runs for ``--seconds`` after a
warm-up; ``uptime`` is printed before and after (the machine is shared).

    PYTHONPATH=. python benchmarks/env_throughput.py                 # the table
    PYTHONPATH=. python benchmarks/env_throughput.py --seconds 0.3   # smoke

The pool is seeds 0..``--pool-size``-1, generated once before the rows (its time is printed). Run
with an older checkout on ``PYTHONPATH`` the pool rows are skipped, so the same command measures
the code before and after.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym

# appended, not inserted: a checkout named on PYTHONPATH (the code before a change) wins
sys.path.append(str(Path(__file__).resolve().parents[1]))

import bookshelf_env  # noqa: E402  registers BookPlace-v0

HAS_POOL = hasattr(bookshelf_env, "InstancePool")


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _rate(run_once, episodes_per_call: int, seconds: float) -> float:
    """Episodes per second of ``run_once`` over at least ``seconds`` after two warm-up calls."""
    run_once()
    run_once()
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        run_once()
        calls += 1
    return calls * episodes_per_call / elapsed


def single(kwargs: dict, seconds: float, step: bool) -> float:
    env = gym.make("BookPlace-v0", **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)

    def once() -> None:
        env.reset()
        if step:
            env.step(env.action_space.sample())

    try:
        return _rate(once, 1, seconds)
    finally:
        env.close()


def vector(n: int, mode: str, kwargs: dict, seconds: float) -> float:
    envs = gym.make_vec("BookPlaceVec-v0", n, vectorization_mode=mode, **kwargs)
    try:
        envs.reset(seed=0)
        envs.action_space.seed(0)
        return _rate(lambda: envs.step(envs.action_space.sample()), n, seconds)
    finally:
        envs.close()


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=4.0, help="measured time per row (s)")
    parser.add_argument("--pool-size", type=int, default=1500, help="seeds 0..K-1 in the pool")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4], help="vector env sizes")
    args = parser.parse_args(argv)
    print(f"uptime before: {_uptime()}", flush=True)
    pools: list[tuple[str, dict]] = [("no pool", {})]
    workloads: list[tuple[str, dict]] = [("absolute", {})]
    if HAS_POOL:
        start = time.perf_counter()
        pool = bookshelf_env.InstancePool.generate(range(args.pool_size))
        took = time.perf_counter() - start
        print(f"pool of {args.pool_size} instances generated in {took:.1f} s", flush=True)
        pools.append((f"pool {args.pool_size}", {"instance_pool": pool}))
        workloads.append(("residual", {"action_mode": "residual", "reward_mode": "improvement"}))
    else:
        print("this checkout has no InstancePool or residual mode: those rows skipped", flush=True)
    rows: list[dict] = []
    for work, work_kwargs in workloads:
        for label, pool_kwargs in pools:
            kwargs = {**work_kwargs, **pool_kwargs}
            cases = [("single env, reset only", lambda k=kwargs: single(k, args.seconds, step=False))]
            cases.append(("single env, reset + step", lambda k=kwargs: single(k, args.seconds, step=True)))
            for mode in ("sync", "async"):
                for n in args.sizes:
                    cases.append(
                        (
                            f"BookPlaceVec-v0 {mode} n = {n}",
                            lambda n=n, m=mode, k=kwargs: vector(n, m, k, args.seconds),
                        )
                    )
            for what, measure in cases:
                rate = measure()
                rows.append({"action": work, "env": what, "pool": label, "rate": rate})
                print(f"  {work:<9} {what:<28} {label:<10} {rate:8.1f} episodes/s", flush=True)
    single_rate = {
        (r["action"], r["pool"]): r["rate"] for r in rows if r["env"] == "single env, reset + step"
    }
    print("\n| action | env | pool | episodes/s | × single, same setting | × single, absolute, no pool |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        same = r["rate"] / single_rate[(r["action"], r["pool"])]
        today = r["rate"] / single_rate[("absolute", "no pool")]
        print(f"| {r['action']} | {r['env']} | {r['pool']} | {r['rate']:.0f} | {same:.2f} | {today:.2f} |")
    print(f"\nuptime after: {_uptime()}")
    return rows


if __name__ == "__main__":
    main()
