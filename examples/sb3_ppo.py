"""Train stable-baselines3 PPO (or SAC) on BookPlace-v0 and judge it with the project's evaluation.

    python examples/sb3_ppo.py --timesteps 20000 --out runs/sb3        # a real budget (~10 min)
    python examples/sb3_ppo.py --timesteps 256 --n-eval 5 --out /tmp/t  # a smoke run

BookPlace is a one-step contextual bandit: the policy maps Θ to the poses of all N + 1 books at
once and the verifier pays it. The model is saved, then evaluated through ``evaluate.py`` as the
method ``sb3`` beside the constructive baseline on the same seeded test instances, with success
judged by ``verify``. Expect a learned policy to fail often: four books placed by a Gaussian policy
nearly always overlap. That is the honest answer for an unstructured RL baseline.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import bookshelf_env  # noqa: F401  registers BookPlace-v0
from bookplace import SolverPolicy, register_policy
from bookplace.commands import evaluate
from bookshelf_env import action_to_placement
from bookshelf_env.instance import Instance
from bookshelf_env.verify import objective
from solvers.result import SolveResult


@dataclass(frozen=True)
class Args:
    algo: str = "ppo"  # ppo or sac
    timesteps: int = 20_000  # environment steps (= episodes) of training
    n_eval: int = 100  # test instances
    seed: int = 0
    out: Path = Path("runs/sb3")


class SB3PlacementSolver:
    """An SB3 model behind the solver interface: Θ in, its deterministic placement out.

    ``found`` is True whenever the model produced a placement: a policy makes no claim of its own,
    so its "solver-claimed" column is 100 % and only ``verify`` says whether it worked.
    """

    def __init__(self, model) -> None:
        self.model = model

    def solve(self, instance: Instance, guess: object = None, trial: int = 1) -> SolveResult:
        start = time.perf_counter()
        action, _ = self.model.predict(instance.theta.astype(np.float32), deterministic=True)
        placement = action_to_placement(np.clip(action, -1, 1), instance.shelf, instance.n_books)
        elapsed = time.perf_counter() - start
        return SolveResult(
            True, placement, objective(instance, placement), "policy", trials=trial, wall_time=elapsed,
            solver_time=elapsed,
        )  # fmt: skip


def train(args: Args):
    from stable_baselines3 import PPO, SAC

    env = gym.make("BookPlace-v0")
    if args.algo == "ppo":
        # One-step episodes: gamma is irrelevant; short rollouts keep updates frequent.
        model = PPO(
            "MlpPolicy", env, n_steps=256, batch_size=64, gamma=0.0, seed=args.seed, verbose=0, device="cpu"
        )
    elif args.algo == "sac":
        model = SAC("MlpPolicy", env, gamma=0.0, learning_starts=100, seed=args.seed, verbose=0, device="cpu")
    else:
        raise ValueError(f"--algo must be ppo or sac, got {args.algo!r}")
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, progress_bar=False)
    print(f"trained {args.algo} for {args.timesteps} steps in {time.perf_counter() - start:.0f} s")
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / f"{args.algo}_bookplace")
    return model


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--algo", default="ppo", choices=["ppo", "sac"])
    parser.add_argument("--timesteps", type=int, default=20_000)
    parser.add_argument("--n-eval", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/sb3"))
    ns = parser.parse_args(argv)
    args = Args(ns.algo, ns.timesteps, ns.n_eval, ns.seed, ns.out)
    model = train(args)
    name = f"sb3_{args.algo}"  # one id per algorithm, so runs into the same --out do not mix
    # a closure over the trained model lives in this process only: evaluate with --jobs 1
    register_policy(
        name,
        lambda *, n_books, data, learner: SolverPolicy(SB3PlacementSolver(model), guess=None),
        description=f"SB3 {args.algo.upper()}, {args.timesteps} steps, deterministic action",
        label=f"SB3 {args.algo.upper()}",
        note=f"{args.timesteps} steps",
        solver="stable-baselines3",
        overwrite=True,
    )
    evaluate.main(
        ["--methods", "constructive", name, "--n-test", str(args.n_eval), "--out", str(args.out / "eval")]
    )


if __name__ == "__main__":
    main()
