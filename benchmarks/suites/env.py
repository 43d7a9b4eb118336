"""BookPlace-v0's throughput: one-step episodes per second, reset and step timed apart.

Each episode is ``reset(seed=seed + i)`` (a fresh instance: generation with its pymunk settle)
and one ``step``: with the constructive placement as the action (it verifies), or with a random
action from the seeded action space (it fails, mostly on the geometry, so verify skips physics).
Wall clock, one process.

    python benchmarks/run.py env --n 200
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import gymnasium as gym
from harness import Row, share, spread, suite

from bookshelf_env import ENV_ID
from bookshelf_env.env import placement_to_action
from solvers.constructive import constructive_placement


@dataclass(frozen=True)
class Args:
    n: int = field(default=200, metadata={"help": "episodes per action kind"})
    seed: int = field(default=0, metadata={"help": "reset seed of the first episode"})
    n_books: int = field(default=3, metadata={"help": "stored books N"})

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"env needs n >= 1, got {self.n}")


@suite("env", Args)
def run(args: Args) -> list[Row]:
    """Episodes/s and the reset and step latencies of BookPlace-v0 for two kinds of action."""
    env = gym.make(ENV_ID, n_books=args.n_books)
    env.action_space.seed(args.seed)
    rows: list[Row] = []
    for kind in ("constructive", "random"):
        resets, steps, ok = [], [], 0
        for i in range(args.n):
            t0 = time.perf_counter()
            env.reset(seed=args.seed + i)
            t1 = time.perf_counter()
            if kind == "constructive":
                inst = env.unwrapped.instance
                action = placement_to_action(constructive_placement(inst), inst.shelf)
            else:
                action = env.action_space.sample()
            t2 = time.perf_counter()
            _, _, _, _, step_info = env.step(action)
            t3 = time.perf_counter()
            resets.append((t1 - t0) * 1e3)
            steps.append((t3 - t2) * 1e3)
            ok += step_info["success"]
        total_s = (sum(resets) + sum(steps)) / 1e3
        rows += [
            Row("episodes_per_s", args.n / total_s, "episodes/s", {"action": kind, "env": ENV_ID}),
            *spread(resets, "ms", action=kind, what="reset"),
            *spread(steps, "ms", action=kind, what="step"),
            share("success", ok, args.n, action=kind),
        ]
    env.close()
    return rows
