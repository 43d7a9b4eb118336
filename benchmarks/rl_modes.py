"""SB3 PPO and SAC on BookPlace-v0 in each reward mode × action mode, judged by ``verify``.

Each run trains with fixed settings (PPO n_steps 256, batch 64, gamma 0; SAC gamma 0,
learning_starts 100; otherwise SB3 defaults, ``device="cpu"``: issue 17's sweep; the tuned,
published baseline is ``examples/sb3_ppo.py`` with ``examples/hyperparams/``) for a bounded number
of steps, then places the test instances (seeds ``TEST_SEED_OFFSET + seed + i``) with the
deterministic action. Success is the verifier's; cost is the mean squared displacement of the
stored books (px²) over the successes. Beside them: the constructive baseline and the delta
mode's zero action (the gap placement, or the shelf centre) on the same instances.

    PYTHONPATH=. python benchmarks/rl_modes.py --timesteps 10000 --n-eval 100
    PYTHONPATH=. python benchmarks/rl_modes.py --timesteps 256 --n-eval 5 --algos ppo  # smoke

Each finished run is appended to ``<out>/results.jsonl`` at once (a cut-short sweep keeps what
it has); the table and ``uptime`` before and after are printed at the end.
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import bookshelf_env  # noqa: F401  registers BookPlace-v0
from bookshelf_env import TEST_SEED_OFFSET, DeltaScale, Instance, sample_instance, verify
from bookshelf_env.env import ACTION_MODES, REWARD_MODES
from bookshelf_env.gap import default_placement
from solvers.constructive import constructive_placement

ALGOS = ("ppo", "sac")


@dataclass(frozen=True)
class Args:
    algos: tuple[str, ...] = ALGOS
    reward_modes: tuple[str, ...] = REWARD_MODES
    action_modes: tuple[str, ...] = ACTION_MODES
    timesteps: int = 10_000  # environment steps (= episodes) per run
    n_eval: int = 100  # test instances
    seed: int = 0
    out: Path = Path("runs/rl_modes")
    delta_scale: DeltaScale | None = None  # the delta mode's scale; None is DeltaScale()

    def __post_init__(self) -> None:
        for name, values, allowed in (
            ("algos", self.algos, ALGOS),
            ("reward_modes", self.reward_modes, REWARD_MODES),
            ("action_modes", self.action_modes, ACTION_MODES),
        ):
            bad = [v for v in values if v not in allowed]
            if bad or not values:
                raise ValueError(f"Args.{name} must be a non-empty subset of {allowed}, got {values!r}")
        if self.timesteps < 1 or self.n_eval < 1:
            raise ValueError(
                f"Args needs timesteps >= 1 and n_eval >= 1, got {self.timesteps}, {self.n_eval}"
            )


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _progress_callback(total: int, label: str):
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        """Prints steps done, the mean reward and the success rate of the last 1000 episodes."""

        def __init__(self) -> None:
            super().__init__()
            self.start = time.perf_counter()
            self.rewards: list[float] = []
            self.successes: list[bool] = []

        def _on_step(self) -> bool:
            self.rewards.extend(float(r) for r in self.locals["rewards"])
            self.successes.extend(bool(i.get("success", False)) for i in self.locals["infos"])
            if self.num_timesteps % 1000 == 0 or self.num_timesteps == total:
                r, s = self.rewards[-1000:], self.successes[-1000:]
                print(
                    f"  {label}: {self.num_timesteps}/{total} steps, "
                    f"{time.perf_counter() - self.start:.0f} s, "
                    f"last-1000 reward {np.mean(r):.3f}, success {100 * np.mean(s):.1f} %",
                    flush=True,
                )
            return True

    return Progress()


def _env_kwargs(reward_mode: str, action_mode: str, args: Args) -> dict:
    kwargs = {"reward_mode": reward_mode, "action_mode": action_mode}
    if action_mode == "delta" and args.delta_scale is not None:
        kwargs["delta_scale"] = args.delta_scale
    return kwargs


def train(algo: str, reward_mode: str, action_mode: str, args: Args):
    """One SB3 model trained on ``BookPlace-v0`` with these modes."""
    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(1)
    env = gym.make("BookPlace-v0", **_env_kwargs(reward_mode, action_mode, args))
    if algo == "ppo":
        model = PPO(
            "MlpPolicy", env, n_steps=256, batch_size=64, gamma=0.0, seed=args.seed, verbose=0, device="cpu"
        )
    else:
        model = SAC("MlpPolicy", env, gamma=0.0, learning_starts=100, seed=args.seed, verbose=0, device="cpu")
    label = f"{algo}/{reward_mode}/{action_mode}"
    model.learn(total_timesteps=args.timesteps, callback=_progress_callback(args.timesteps, label))
    return model


def judge(placements: list[np.ndarray | None], instances: list[Instance]) -> dict[str, float]:
    """Verified success (%) and mean cost over the successes (px²)."""
    costs = []
    for inst, p in zip(instances, placements, strict=True):
        if p is not None:
            v = verify(inst, p)
            if v.success:
                costs.append(v.cost)
    return {
        "success_pct": 100.0 * len(costs) / len(instances),
        "mean_cost": float(np.mean(costs)) if costs else float("nan"),
    }


def model_placements(model, env_kwargs: dict, instances: list[Instance]) -> list[np.ndarray]:
    """The deterministic action's placement on each instance, through the env's own mapping."""
    env = gym.make("BookPlace-v0", **env_kwargs).unwrapped
    out = []
    for inst in instances:
        obs, _ = env.reset(options={"instance": inst})
        action, _ = model.predict(obs, deterministic=True)
        out.append(env.to_placement(np.clip(action, -1.0, 1.0)))
    return out


def run(args: Args) -> list[dict]:
    load_before = _uptime()
    print(f"uptime before: {load_before}", flush=True)
    seeds = [TEST_SEED_OFFSET + args.seed + i for i in range(args.n_eval)]
    instances = [sample_instance(np.random.default_rng(s)) for s in seeds]
    args.out.mkdir(parents=True, exist_ok=True)
    results_path = args.out / "results.jsonl"
    rows = [
        {"method": "constructive", **judge([constructive_placement(i) for i in instances], instances)},
        {"method": "delta zero action", **judge([default_placement(i) for i in instances], instances)},
    ]
    for algo, reward_mode, action_mode in itertools.product(args.algos, args.reward_modes, args.action_modes):
        start = time.perf_counter()
        model = train(algo, reward_mode, action_mode, args)
        train_s = time.perf_counter() - start
        row = {
            "method": algo,
            "reward_mode": reward_mode,
            "action_mode": action_mode,
            "timesteps": args.timesteps,
            "delta_scale": str(args.delta_scale or DeltaScale()) if action_mode == "delta" else None,
            "train_s": round(train_s, 1),
            **judge(
                model_placements(model, _env_kwargs(reward_mode, action_mode, args), instances), instances
            ),
        }
        print(f"  -> {row}", flush=True)
        rows.append(row)
        with results_path.open("a") as f:
            f.write(json.dumps({**row, "args": {k: str(v) for k, v in asdict(args).items()}}) + "\n")
    print_table(rows, args)
    print(f"uptime before: {load_before}")
    print(f"uptime after:  {_uptime()}")
    return rows


def print_table(rows: list[dict], args: Args) -> None:
    print(f"\n{args.n_eval} test instances (seeds TEST_SEED_OFFSET + {args.seed} + i), N = 3\n")
    print("| method | reward | action | steps | train s | verified success | mean cost (px², successes) |")
    print("|---|---|---|---|---|---|---|")
    scale = args.delta_scale or DeltaScale()
    for r in rows:
        cost = "—" if np.isnan(r["mean_cost"]) else f"{r['mean_cost']:.1f}"
        print(
            f"| {r['method']} | {r.get('reward_mode', '—')} | {r.get('action_mode', '—')} | "
            f"{r.get('timesteps', '—')} | {r.get('train_s', '—')} | {r['success_pct']:.0f} % | {cost} |"
        )
    print(f"\ndelta scale per action unit: {scale.x_px} px, {scale.y_px} px, {scale.theta_rad} rad")


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    parser.add_argument("--reward-modes", nargs="+", default=list(REWARD_MODES), choices=REWARD_MODES)
    parser.add_argument("--action-modes", nargs="+", default=list(ACTION_MODES), choices=ACTION_MODES)
    parser.add_argument("--timesteps", type=int, default=Args.timesteps)
    parser.add_argument("--n-eval", type=int, default=Args.n_eval)
    parser.add_argument("--seed", type=int, default=Args.seed)
    parser.add_argument("--out", type=Path, default=Args.out)
    parser.add_argument(
        "--delta-scale", type=float, nargs=3, metavar=("X_PX", "Y_PX", "THETA_RAD"), default=None,
        help="the delta mode's scale per action unit (default DeltaScale(): 20 10 0.25)",
    )  # fmt: skip
    ns = parser.parse_args(argv)
    args = Args(
        tuple(ns.algos),
        tuple(ns.reward_modes),
        tuple(ns.action_modes),
        ns.timesteps,
        ns.n_eval,
        ns.seed,
        ns.out,
        None if ns.delta_scale is None else DeltaScale(*ns.delta_scale),
    )
    return run(args)


if __name__ == "__main__":
    main()
