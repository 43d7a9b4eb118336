"""Train stable-baselines3 PPO (or SAC) on BookPlace-v0 and judge it by ``verify`` on seeded test episodes.

    pip install -e '.[rl]'                  # once, from the repository root
    python examples/sb3_ppo.py --out runs/sb3_ppo              # the published PPO baseline
    python examples/sb3_ppo.py --algo sac --out runs/sb3_sac   # SAC beside it
    python examples/sb3_ppo.py --timesteps 64 --n-eval 5 --curve-points 1 --curve-episodes 5 \\
        --pool-size 8 --hyperparam n_steps=32 batch_size=32 --out /tmp/sb3_smoke  # a smoke run
    python examples/sb3_ppo.py --algo sac --timesteps 64 --n-eval 5 --curve-points 1 \\
        --curve-episodes 5 --pool-size 8 --hyperparam learning_starts=32 --out /tmp/t  # a SAC smoke run

Hyperparameters come from ``examples/hyperparams/<algo>.yml`` (rl-baselines3-zoo's layout; the env's
kwargs under ``env_kwargs``); flags override them: ``--action-mode``, ``--reward-mode``,
``--delta-scale``, ``--pool-size``, ``--timesteps`` and ``--hyperparam KEY=VALUE`` (a YAML value).
The defaults train on the residual action over the constructive placement with the improvement
reward (``BookPlaceEnv``'s docstring), from a pool of the training seeds 0..1499.
``--base-policy NAME`` puts any registered policy under the residual instead of the constructive
placement; a data-driven one needs ``--base-data DIR`` (a ``train.py generate`` folder) or
``--base-learner PATH`` (a ``train.py fit`` artifact).

Evaluation protocol: the trained model's deterministic action on ``--n-eval`` test episodes (200 by
default), the seeds ``TEST_SEED_OFFSET + i``, never seen in training; success is decided by
``bookshelf_env.verify`` on the placement the action stands for, reported with its Wilson 95 %
interval; cost is the mean squared displacement of the stored books over the successes (px²).
The zero action and the constructive placement are judged on the same episodes. The learning
curve evaluates the policy the same way at ``--curve-points`` evenly spaced points of training
(and before it) on ``--curve-episodes`` validation episodes (seeds 900 000 + i: training seeds,
outside the pool) and draws verified success and mean cost against env steps, the zero action and
the constructive placement as horizontal lines.

Writes to ``--out``: ``<algo>_bookplace.zip`` (the model), ``results.json`` (the test figures, per
episode too), ``curve.csv``, ``learning_curve.png`` and ``config.json`` (the flags, the
hyperparameters as used, the git commit, library versions, the machine).
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import os
import platform
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import bookshelf_env
from bookplace.evaluation.tables import wilson_interval
from bookplace.policies.base_placement import base_policy
from bookshelf_env import TEST_SEED_OFFSET, InstancePool, verify
from bookshelf_env.gap import constructive_placement

HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams"
VALIDATION_SEED_OFFSET = 900_000  # curve episodes: training seeds, far from the pool's 0..K-1
ENV_ID = "BookPlace-v0"
# keys of a hyperparameter entry that are not the algorithm's keywords (rl-zoo's, and env_kwargs)
META_KEYS = ("policy", "n_envs", "n_timesteps", "env_wrapper", "env_kwargs")


@dataclass(frozen=True)
class Args:
    algo: str = "ppo"  # ppo or sac
    hyperparams: Path | None = None  # YAML file; None: examples/hyperparams/<algo>.yml
    timesteps: int | None = None  # env steps (= episodes) of training; None: the file's n_timesteps
    action_mode: str | None = None  # None: the file's env_kwargs
    reward_mode: str | None = None  # None: the file's env_kwargs
    delta_scale: tuple[float, float, float] | None = None  # px, px, rad per action unit; None: the file's
    pool_size: int | None = None  # training pool, seeds 0..K-1; 0: no pool; None: the file's
    base_policy: str = "constructive"  # a registered policy under the residual action
    base_data: Path | None = None  # train.py generate folder for a data-driven base policy
    base_data_size: int = 1000  # solved training instances of --base-data it is fitted on
    base_learner: Path | None = None  # a saved learner for a data-driven base policy
    hyperparam: tuple[str, ...] = ()  # KEY=VALUE overrides of the algorithm's keywords (YAML values)
    n_eval: int = 200  # test episodes, seeds TEST_SEED_OFFSET + i
    curve_points: int = 10  # learning-curve evaluations during training (0: none)
    curve_episodes: int = 100  # validation episodes per curve point
    seed: int = 0  # training seed (the test seeds do not depend on it)
    out: Path = field(default_factory=lambda: Path("runs/sb3"))

    def __post_init__(self) -> None:
        if self.algo not in ("ppo", "sac"):
            raise ValueError(f"--algo must be ppo or sac, got {self.algo!r}")
        for name in ("n_eval", "curve_episodes", "base_data_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.curve_points < 0 or (self.timesteps is not None and self.timesteps < 1):
            raise ValueError("--curve-points must be >= 0 and --timesteps >= 1")


# ---- configuration ----


def load_hyperparams(args: Args) -> dict[str, Any]:
    """The env id's entry of the YAML file, with the flags' overrides applied."""
    path = args.hyperparams or HYPERPARAMS / f"{args.algo}.yml"
    if not path.is_file():
        raise FileNotFoundError(f"no hyperparameter file {path}")
    entry = dict((yaml.safe_load(path.read_text()) or {}).get(ENV_ID) or {})
    if not entry:
        raise ValueError(f"{path} has no {ENV_ID!r} entry")
    env_kwargs = dict(entry.get("env_kwargs") or {})
    for key in ("action_mode", "reward_mode", "delta_scale"):
        if getattr(args, key) is not None:
            env_kwargs[key] = list(args.delta_scale) if key == "delta_scale" else getattr(args, key)
    if args.pool_size is not None:
        env_kwargs["instance_pool"] = args.pool_size
    if env_kwargs.get("action_mode", "absolute") == "absolute":
        env_kwargs.pop("delta_scale", None)  # the absolute mode has no scale
    entry["env_kwargs"] = env_kwargs
    for item in args.hyperparam:
        key, sep, value = item.partition("=")
        if not sep or key in META_KEYS:
            raise ValueError(f"--hyperparam takes KEY=VALUE of the algorithm's keywords, got {item!r}")
        entry[key] = yaml.safe_load(value)
    if args.timesteps is not None:
        entry["n_timesteps"] = args.timesteps
    entry["source"] = str(path)
    return entry


def make_base(args: Args, n_books: int) -> Any:
    """The ``base_policy=`` object of ``--base-policy`` (the name resolved in the application layer)."""
    data = None
    if args.base_data is not None:
        from learners.dataset import load

        data = load(args.base_data).solved(args.base_data_size)
    try:
        return base_policy(args.base_policy, n_books=n_books, data=data, learner_path=args.base_learner)
    except ValueError as e:
        raise SystemExit(
            f"--base-policy {args.base_policy}: {e} (flags: --base-data DIR or --base-learner PATH)"
        ) from e


def _wrappers(spec: Any) -> list[tuple[type, dict]]:
    """rl-zoo's ``env_wrapper``: a dotted class name, or a list of names or {name: kwargs}."""
    items = [] if spec is None else spec if isinstance(spec, list) else [spec]
    out = []
    for item in items:
        name, kwargs = next(iter(item.items())) if isinstance(item, dict) else (item, None)
        module, _, attr = str(name).rpartition(".")
        # YAML floats as float32 scalars: RescaleObservation then builds a float32 box without a warning
        kwargs = {k: np.float32(v) if isinstance(v, float) else v for k, v in (kwargs or {}).items()}
        out.append((getattr(importlib.import_module(module), attr), kwargs))
    return out


def make_env(env_kwargs: dict, wrappers: list[tuple[type, dict]], **extra: Any) -> gym.Env:
    env = gym.make(ENV_ID, **{**env_kwargs, **extra})
    for cls, kwargs in wrappers:
        env = cls(env, **kwargs)
    return env


# ---- evaluation ----


def evaluate_policy(act, env: gym.Env, seeds: list[int]) -> dict[str, Any]:
    """``act(obs) -> action`` on one episode per seed; success from ``verify`` on the placement."""
    base = env.unwrapped
    successes, costs, episodes = 0, [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        _, reward, *_, info = env.step(act(obs))
        placement = info["placement"]
        ok = (
            bool(np.all(np.isfinite(placement))) and verify(base.instance, placement, base.tolerances).success
        )
        successes += ok
        if ok:
            costs.append(float(info["cost"]))
        episodes.append({"seed": seed, "success": ok, "cost": float(info["cost"]), "reward": float(reward)})
    lo, hi = wilson_interval(successes, len(seeds))
    return {
        "n": len(seeds),
        "successes": successes,
        "success_pct": 100.0 * successes / len(seeds),
        "ci95_pct": [100.0 * lo, 100.0 * hi],
        "mean_cost": float(np.mean(costs)) if costs else float("nan"),
        "episodes": episodes,
    }


def constructive_figures(instances: list, tolerances) -> dict[str, Any]:
    """The constructive placement on the same instances, judged by ``verify``."""
    ok, costs = 0, []
    for inst in instances:
        verdict = verify(inst, constructive_placement(inst), tolerances)
        ok += verdict.success
        costs += [verdict.cost] if verdict.success else []
    lo, hi = wilson_interval(ok, len(instances))
    return {
        "n": len(instances),
        "successes": ok,
        "success_pct": 100.0 * ok / len(instances),
        "ci95_pct": [100.0 * lo, 100.0 * hi],
        "mean_cost": float(np.mean(costs)) if costs else float("nan"),
    }


def model_actor(model):
    return lambda obs: model.predict(obs, deterministic=True)[0]


def zero_actor(env: gym.Env):
    zeros = np.zeros(env.action_space.shape, dtype=np.float32)
    return lambda obs: zeros


def _curve_callback(model_eval, every: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class Curve(BaseCallback):
        """Evaluates the policy every ``every`` env steps (on the validation episodes)."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = every

        def _on_step(self) -> bool:
            if every > 0 and self.num_timesteps >= self.next_at:
                model_eval(self.num_timesteps)
                self.next_at += every
            return True

    return Curve()


def plot_curve(rows: list[dict], lines: dict[str, dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["steps"] for r in rows]
    fig, (ax_s, ax_c) = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    lo = [r["success_pct"] - r["ci95_pct"][0] for r in rows]
    hi = [r["ci95_pct"][1] - r["success_pct"] for r in rows]
    ax_s.errorbar(
        steps, [r["success_pct"] for r in rows], yerr=[lo, hi], marker="o", capsize=3, label="agent"
    )
    ax_c.plot(steps, [r["mean_cost"] for r in rows], marker="o", label="agent")
    styles = {"zero action": ("tab:gray", "--"), "constructive placement": ("tab:green", ":")}
    for name, fig_row in lines.items():
        colour, style = styles.get(name, ("tab:red", "-."))
        ax_s.axhline(fig_row["success_pct"], color=colour, linestyle=style, label=name)
        ax_c.axhline(fig_row["mean_cost"], color=colour, linestyle=style, label=name)
    ax_s.set(xlabel="env steps", ylabel="verified success (%)", title="verified success (Wilson 95 %)")
    ax_c.set(xlabel="env steps", ylabel="mean cost of successes (px²)", title="mean cost")
    ax_s.legend(loc="lower right", fontsize=8)
    ax_c.legend(loc="upper right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---- the run ----


def _provenance() -> dict[str, Any]:
    import stable_baselines3
    import torch

    root = Path(__file__).resolve().parents[1]
    commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True)
    status = ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"]
    dirty = subprocess.run(status, capture_output=True, text=True)
    return {
        "git_commit": commit.stdout.strip(),
        "git_dirty": bool(dirty.stdout.strip()),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores",
        "load_average": os.getloadavg(),
        "versions": {
            "python": platform.python_version(),
            "gymnasium": gym.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "numpy": np.__version__,
        },
    }


def run(args: Args) -> dict[str, Any]:
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)  # 2 shared cores: the env steps are the work, not the small network
    hyper = load_hyperparams(args)
    env_kwargs = dict(hyper["env_kwargs"])
    n_books = int(env_kwargs.get("n_books", 3))
    wrappers = _wrappers(hyper.get("env_wrapper"))
    uses_base = env_kwargs.get("action_mode") == "residual" or env_kwargs.get("reward_mode") == "improvement"
    if args.base_policy != "constructive" or args.base_data or args.base_learner:
        if not uses_base:
            raise SystemExit("--base-policy needs --action-mode residual or --reward-mode improvement")
        env_kwargs["base_policy"] = make_base(args, n_books)
    pool_seeds = env_kwargs.pop("instance_pool", 0) or 0
    start = time.perf_counter()
    probe = gym.make(ENV_ID, **{k: v for k, v in env_kwargs.items() if k != "base_policy"}).unwrapped
    config = probe.generator_config
    if pool_seeds:
        env_kwargs["instance_pool"] = InstancePool.generate(range(int(pool_seeds)), config)
    test_seeds = [TEST_SEED_OFFSET + i for i in range(args.n_eval)]
    curve_seeds = [VALIDATION_SEED_OFFSET + i for i in range(args.curve_episodes)]
    test_pool = InstancePool.generate(test_seeds, config)
    curve_pool = InstancePool.generate(curve_seeds, config) if args.curve_points else None
    print(
        f"pools generated in {time.perf_counter() - start:.1f} s: {pool_seeds} training, "
        f"{len(test_seeds)} test, {len(curve_seeds) if curve_pool else 0} validation instances",
        flush=True,
    )

    algo_kwargs = {k: v for k, v in hyper.items() if k not in (*META_KEYS, "source")}
    n_envs, total = int(hyper.get("n_envs", 1)), int(hyper["n_timesteps"])
    venv = make_vec_env(
        lambda: make_env(env_kwargs, wrappers), n_envs=n_envs, seed=args.seed
    )  # DummyVecEnv: the envs share the pool and the base policy in memory
    cls = {"ppo": PPO, "sac": SAC}[args.algo]
    model = cls(
        hyper.get("policy", "MlpPolicy"), venv, seed=args.seed, device="cpu", verbose=0, **algo_kwargs
    )

    eval_kwargs = {k: v for k, v in env_kwargs.items() if k != "instance_pool"}
    curve_rows: list[dict] = []
    lines: dict[str, dict] = {}
    start = time.perf_counter()
    if curve_pool is not None:
        curve_env = make_env(eval_kwargs, wrappers, instance_pool=curve_pool)
        lines["zero action"] = evaluate_policy(zero_actor(curve_env), curve_env, curve_seeds)
        lines["constructive placement"] = constructive_figures(list(curve_pool.instances), probe.tolerances)

        def curve_point(steps: int) -> None:
            fig = evaluate_policy(model_actor(model), curve_env, curve_seeds)
            row = {"steps": steps, "train_s": round(time.perf_counter() - start, 1), **fig}
            row.pop("episodes")
            curve_rows.append(row)
            print(
                f"  {steps:>7} steps, {row['train_s']:>6.0f} s: verified {fig['successes']}/{fig['n']}, "
                f"mean cost {fig['mean_cost']:.1f} px²",
                flush=True,
            )

        curve_point(0)
        every = max(1, total // args.curve_points) if args.curve_points else 0
        callback = _curve_callback(curve_point, every)
    else:
        callback = None
    train_start = time.perf_counter()
    model.learn(total_timesteps=total, callback=callback, progress_bar=False)
    train_s = time.perf_counter() - train_start
    if curve_pool is not None and curve_rows[-1]["steps"] < total:  # a budget the points did not reach
        curve_point(model.num_timesteps)
    print(f"trained {args.algo} for {model.num_timesteps} steps in {train_s:.0f} s", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / f"{args.algo}_bookplace")

    test_env = make_env(eval_kwargs, wrappers, instance_pool=test_pool)
    results = {
        "agent": evaluate_policy(model_actor(model), test_env, test_seeds),
        "zero action": evaluate_policy(zero_actor(test_env), test_env, test_seeds),
        "constructive placement": constructive_figures(list(test_pool.instances), probe.tolerances),
    }
    summary = {
        "algo": args.algo,
        "timesteps": model.num_timesteps,
        "train_s": round(train_s, 1),
        "test_seeds": [test_seeds[0], test_seeds[-1]],
        **{k: {kk: vv for kk, vv in v.items() if kk != "episodes"} for k, v in results.items()},
    }
    (args.out / "results.json").write_text(json.dumps({**summary, "per_episode": {
        k: v["episodes"] for k, v in results.items() if "episodes" in v}}, indent=1))  # fmt: skip
    if curve_rows:
        with (args.out / "curve.csv").open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(
                ["steps", "train_s", "successes", "n", "success_pct", "ci95_lo", "ci95_hi", "mean_cost"]
            )
            for r in curve_rows:
                writer.writerow([r["steps"], r["train_s"], r["successes"], r["n"], r["success_pct"],
                                 *r["ci95_pct"], r["mean_cost"]])  # fmt: skip
        modes = f"{env_kwargs.get('action_mode', 'absolute')} / {env_kwargs.get('reward_mode', 'sparse')}"
        plot_curve(curve_rows, lines, args.out / "learning_curve.png",
                   f"{args.algo.upper()} on {ENV_ID} ({modes}, base {args.base_policy}): "
                   f"{len(curve_seeds)} validation episodes, deterministic")  # fmt: skip
    shown = {k: (str(v) if k in ("instance_pool", "base_policy") else v) for k, v in env_kwargs.items()}
    config_out = {
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(args).items()},
        "hyperparams": {**hyper, "env_kwargs": {**shown, "instance_pool": pool_seeds}},
        "provenance": _provenance(),
    }
    (args.out / "config.json").write_text(json.dumps(config_out, indent=1, default=str))
    print_summary(summary)
    return summary


def print_summary(summary: dict[str, Any]) -> None:
    lo, hi = summary["test_seeds"]
    print(f"\n{summary['agent']['n']} test episodes (seeds {lo}..{hi}), deterministic, success by verify\n")
    print("| policy | verified | 95 % CI | mean cost (px², successes) |\n|---|---|---|---|")
    for name in ("agent", "zero action", "constructive placement"):
        r = summary[name]
        label = f"{summary['algo'].upper()}, {summary['timesteps']} steps" if name == "agent" else name
        print(f"| {label} | {r['successes']}/{r['n']} ({r['success_pct']:.1f} %) | "
              f"[{r['ci95_pct'][0]:.1f}, {r['ci95_pct'][1]:.1f}] | {r['mean_cost']:.1f} |")  # fmt: skip


def parse_args(argv: list[str] | None = None) -> Args:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--algo", default="ppo", choices=["ppo", "sac"])
    parser.add_argument(
        "--hyperparams", type=Path, default=None, help="YAML file (default: hyperparams/<algo>.yml)"
    )
    parser.add_argument(
        "--timesteps", type=int, default=None, help="env steps of training (default: the file's)"
    )
    parser.add_argument("--action-mode", choices=bookshelf_env.env.ACTION_MODES, default=None)
    parser.add_argument("--reward-mode", choices=bookshelf_env.env.REWARD_MODES, default=None)
    parser.add_argument(
        "--delta-scale", type=float, nargs=3, metavar=("X_PX", "Y_PX", "THETA_RAD"), default=None
    )
    parser.add_argument("--pool-size", type=int, default=None, help="training pool, seeds 0..K-1 (0: none)")
    parser.add_argument("--base-policy", default="constructive", help="registered policy under the residual")
    parser.add_argument(
        "--base-data", type=Path, default=None, help="train.py generate folder (data-driven base)"
    )
    parser.add_argument(
        "--base-data-size", type=int, default=1000, help="solved rows of --base-data to fit on"
    )
    parser.add_argument("--base-learner", type=Path, default=None, help="saved learner (data-driven base)")
    parser.add_argument(
        "--hyperparam", nargs="+", default=[], metavar="KEY=VALUE", help="algorithm overrides"
    )
    parser.add_argument("--n-eval", type=int, default=200, help="test episodes from TEST_SEED_OFFSET")
    parser.add_argument("--curve-points", type=int, default=10, help="learning-curve evaluations (0: none)")
    parser.add_argument("--curve-episodes", type=int, default=100, help="validation episodes per curve point")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: runs/sb3_<algo>)")
    ns = parser.parse_args(argv)
    values = vars(ns)
    values["delta_scale"] = None if ns.delta_scale is None else tuple(ns.delta_scale)
    values["hyperparam"] = tuple(ns.hyperparam)
    values["out"] = ns.out or Path(f"runs/sb3_{ns.algo}")
    return Args(**values)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    return run(parse_args(argv))


if __name__ == "__main__":
    main()
