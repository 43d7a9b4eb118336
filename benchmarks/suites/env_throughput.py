"""Env throughput: episodes (reset + step) per second, single env and BookPlaceVec-v0, with and without
an instance pool.

Rows: a single env (reset only, reset + step), then ``BookPlaceVec-v0`` sync and async at n = 1, 2,
4 (same-step autoreset: one vector step is n whole episodes), each without and with a pool of the
seeds 0..``pool_size``-1, for two workloads of random actions (uniform in [-1, 1], drawn before the
timing): the absolute mode, as in issue 27's measurement (almost every placement fails its geometry,
so physics rarely runs), and the residual mode with the improvement reward, what the RL baseline
trains on (almost every placement verifies, so the stability test runs on each). Each row is timed
for ``seconds`` after two warm-up calls. Rows carry ``x_single``: the rate over the single env's
reset + step in the same workload and pool setting.

    python benchmarks/run.py env_throughput                 # about 3 min, plus the pool (about 20 s)
    python benchmarks/run.py env_throughput --seconds 0.2 --pool-size 20 --sizes 1 2   # smoke

With a checkout from before the pool first on ``PYTHONPATH`` (``bookshelf_env`` without
``InstancePool``), only the rows that checkout has are measured, tagged ``code: "no pool"``: the
same command measures the env before and after.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
from harness import Row, suite

import bookshelf_env

HAS_POOL = hasattr(bookshelf_env, "InstancePool")


@dataclass(frozen=True)
class Args:
    seconds: float = field(default=4.0, metadata={"help": "measured time per row (s)"})
    pool_size: int = field(default=1500, metadata={"help": "seeds 0..K-1 in the pool"})
    sizes: tuple[int, ...] = field(default=(1, 2, 4), metadata={"help": "vector env sizes"})

    def __post_init__(self) -> None:
        if self.seconds <= 0 or self.pool_size < 1 or not self.sizes or min(self.sizes) < 1:
            raise ValueError(
                f"env_throughput needs seconds > 0, pool_size >= 1 and sizes >= 1, got {self.seconds}, "
                f"{self.pool_size}, {self.sizes}"
            )


def _rate(run_once: Callable[[], object], episodes_per_call: int, seconds: float) -> float:
    """Episodes per second of ``run_once`` over at least ``seconds``, after two warm-up calls."""
    run_once()
    run_once()
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        run_once()
        calls += 1
    return calls * episodes_per_call / elapsed


def _actions(shape: tuple[int, ...], seed: int = 0) -> Callable[[], np.ndarray]:
    """Random actions in [-1, 1], drawn up front (``Box.sample`` per call costs more than a pool
    reset) and handed out in turn."""
    table = np.random.default_rng(seed).uniform(-1.0, 1.0, (1024, *shape)).astype(np.float32)
    counter = iter(range(1 << 62))
    return lambda: table[next(counter) % len(table)]


def _single(kwargs: dict, seconds: float, step: bool) -> float:
    env = gym.make("BookPlace-v0", **kwargs)
    env.reset(seed=0)
    action = _actions(env.action_space.shape)

    def once() -> None:
        env.reset()
        if step:
            env.step(action())

    try:
        return _rate(once, 1, seconds)
    finally:
        env.close()


def _vector(n: int, mode: str, kwargs: dict, seconds: float) -> float:
    # BookPlaceVec-v0 spelled out, so a checkout whose id reset on the next step in sync / async
    # mode is measured the same way
    same_step = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
    envs = gym.make_vec("BookPlace-v0", n, vectorization_mode=mode, vector_kwargs=same_step, **kwargs)
    try:
        envs.reset(seed=0)
        action = _actions(envs.action_space.shape)
        return _rate(lambda: envs.step(action()), n, seconds)
    finally:
        envs.close()


@suite("env_throughput", Args)
def run(args: Args) -> list[Row]:
    """Episodes per second of the single and vector envs, without and with the instance pool."""
    code = "pool" if HAS_POOL else "no pool"
    pools: list[tuple[str, dict]] = [("none", {})]
    workloads: list[tuple[str, dict]] = [("absolute", {})]
    rows: list[Row] = []
    if HAS_POOL:
        start = time.perf_counter()
        pool = bookshelf_env.InstancePool.generate(range(args.pool_size))
        took = time.perf_counter() - start
        rows.append(Row("pool_generation", args.pool_size / took, "instances/s", {"n": args.pool_size}))
        pools.append((f"{args.pool_size} seeds", {"instance_pool": pool}))
        workloads.append(("residual", {"action_mode": "residual", "reward_mode": "improvement"}))
    for work, work_kwargs in workloads:
        for pool_label, pool_kwargs in pools:
            kwargs = {**work_kwargs, **pool_kwargs}
            params = {"code": code, "action": work, "pool": pool_label}
            reset_only = _single(kwargs, args.seconds, step=False)
            single = _single(kwargs, args.seconds, step=True)
            rows.append(
                Row("episodes_per_s", reset_only, "episodes/s", {**params, "env": "single, reset only"})
            )
            rows.append(
                Row("episodes_per_s", single, "episodes/s", {**params, "env": "single", "x_single": 1.0})
            )
            for mode in ("sync", "async"):
                for n in args.sizes:
                    rate = _vector(n, mode, kwargs, args.seconds)
                    where = {
                        **params,
                        "env": f"BookPlaceVec-v0 {mode}",
                        "n": n,
                        "x_single": round(rate / single, 2),
                    }
                    rows.append(Row("episodes_per_s", rate, "episodes/s", where))
    return rows
