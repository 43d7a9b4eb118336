"""The env's named options: reward_mode, action_mode, and same-step vector envs (issues 17, 27)."""

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import bookshelf_env
from bookshelf_env import DeltaScale, make_vec_env, placement_to_action
from bookshelf_env.env import ACTION_MODES, FAILURE_REWARD, REWARD_MODES, dense_reward, violation_score
from bookshelf_env.gap import default_placement
from bookshelf_env.verify import verify
from solvers.constructive import constructive_placement, gap_placement, in_hand_footprint

ROOT = Path(__file__).resolve().parents[1]
MODES = [(r, a) for r in REWARD_MODES for a in ACTION_MODES]


@pytest.mark.parametrize(("reward_mode", "action_mode"), MODES)
def test_every_mode_passes_gymnasium_check_env_without_warnings(reward_mode, action_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("BookPlace-v0", reward_mode=reward_mode, action_mode=action_mode)
        check_env(env.unwrapped)


@pytest.mark.parametrize(("reward_mode", "action_mode"), MODES)
def test_every_mode_passes_stable_baselines3_check_env_without_warnings(reward_mode, action_mode):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make("BookPlace-v0", reward_mode=reward_mode, action_mode=action_mode)
        sb3_checker.check_env(env)


@pytest.mark.parametrize(("reward_mode", "action_mode"), MODES)
def test_every_mode_is_deterministic_given_a_seed(reward_mode, action_mode):
    a, b = (gym.make("BookPlace-v0", reward_mode=reward_mode, action_mode=action_mode) for _ in range(2))
    rng = np.random.default_rng(7)
    for seed in (3, None, None):
        action = rng.uniform(-0.2, 0.2, 12).astype(np.float32)
        oa, _ = a.reset(seed=seed)
        ob, _ = b.reset(seed=seed)
        np.testing.assert_array_equal(oa, ob)
        sa, sb = a.step(action), b.step(action)
        assert sa[1] == sb[1]
        np.testing.assert_array_equal(sa[4]["placement"], sb[4]["placement"])


def test_the_defaults_are_the_paper_modes():
    env = gym.make("BookPlace-v0").unwrapped
    assert (env.reward_mode, env.action_mode) == ("sparse", "absolute")


def test_dense_pays_a_success_as_sparse_and_any_failure_less(instances):
    dense, sparse = gym.make("BookPlace-v0", reward_mode="dense"), gym.make("BookPlace-v0")
    failures = []
    for inst in instances[:20]:
        action = placement_to_action(constructive_placement(inst), inst.shelf)
        dense.reset(options={"instance": inst})
        sparse.reset(options={"instance": inst})
        _, rd, *_, info = dense.step(action)
        _, rs, *_ = sparse.step(action)
        assert info["success"] and dense.unwrapped.last_verdict.success
        assert rd == rs and -1.0 <= rd <= 0.0
        dense.reset(options={"instance": inst})
        _, rf, *_, info = dense.step(np.zeros(12, dtype=np.float32))
        assert not info["success"]
        failures.append(rf)
    assert all(FAILURE_REWARD < r < -1.0 for r in failures)


def test_dense_pays_a_smaller_overlap_more(upright_scene):
    instance, placement = upright_scene  # book 2 spans x up to 22.5; the book in hand is 30 wide
    env = gym.make("BookPlace-v0", reward_mode="dense")
    rewards, depths = [], []
    for x in (36.0, 32.0, 26.0):  # left edge 21, 17, 11: overlaps 1.5, 5.5 and 11.5 px
        p = placement.copy()
        p[-1, 0] = x
        env.reset(options={"instance": instance})
        _, reward, *_, info = env.step(placement_to_action(p, instance.shelf))
        verdict = env.unwrapped.last_verdict
        assert verdict.kinds() == {"overlap"} and info["cost"] == verdict.cost
        depths.append(verdict.violations[0].amount)
        rewards.append(reward)
    assert depths[0] < depths[1] < depths[2]
    assert rewards[0] > rewards[1] > rewards[2] > FAILURE_REWARD
    env.reset(options={"instance": instance})
    assert env.step(placement_to_action(placement, instance.shelf))[1] > rewards[0]


def test_dense_reward_follows_its_formula(upright_scene):
    instance, placement = upright_scene
    p = placement.copy()
    p[-1, 0] = 26.0
    verdict = verify(instance, p)
    s = violation_score(verdict)
    assert s == pytest.approx(verdict.violations[0].amount / 50.0)
    assert dense_reward(verdict, 1.0) == pytest.approx(-1.0 - s / (1.0 + s))


def test_a_non_finite_action_pays_the_failure_reward_in_dense_mode():
    env = gym.make("BookPlace-v0", reward_mode="dense", action_mode="delta")
    env.reset(seed=0)
    _, reward, *_, info = env.step(np.full(12, np.nan, dtype=np.float32))
    assert reward == FAILURE_REWARD and env.unwrapped.last_verdict is None and not info["success"]
    assert info["invalid_action"] and np.isnan(info["cost"]) and np.isnan(info["placement"]).all()


def test_the_delta_zero_action_is_the_documented_default_placement(instances):
    env = gym.make("BookPlace-v0", action_mode="delta")
    seen_gap = seen_centre = False
    for inst in instances[:40]:
        env.reset(options={"instance": inst})
        info = env.step(np.zeros(12, dtype=np.float32))[4]
        placed = info["placement"]
        np.testing.assert_array_equal(placed[:-1], inst.stored_poses)
        np.testing.assert_array_equal(placed, default_placement(inst))
        gap = gap_placement(inst)
        if gap is not None:
            np.testing.assert_array_equal(placed, gap)
            seen_gap = True
        else:
            _, y, angle = in_hand_footprint(inst)  # upright, or lying if taller than the shelf
            np.testing.assert_array_equal(placed[-1], [0.0, y, angle])
            seen_centre = True
    assert seen_gap and seen_centre


def test_a_delta_action_moves_by_the_documented_scale(instances):
    scale = DeltaScale(x_px=5.0, y_px=2.0, theta_rad=0.1)
    env = gym.make("BookPlace-v0", action_mode="delta", delta_scale=scale)
    inst = instances[1]
    env.reset(options={"instance": inst})
    action = np.zeros(12, dtype=np.float32)
    action[[0, 4, 11]] = (1.0, -0.5, 0.25)  # book 0 x, book 1 y, book in hand θ
    placed = env.step(action)[4]["placement"]
    expected = default_placement(inst)
    expected[0, 0] += 5.0
    expected[1, 1] -= 1.0
    expected[3, 2] += 0.025
    np.testing.assert_allclose(placed, expected, rtol=0, atol=1e-12)
    assert DeltaScale().as_array().tolist() == [20.0, 10.0, 0.25]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (
            {"reward_mode": "shaped"},
            ValueError,
            r"reward_mode must be one of \('sparse', 'dense', 'improvement'\), got 'shaped'",
        ),
        ({"action_mode": "relative"}, ValueError, r"action_mode must be one of .*absolute.*got 'relative'"),
        (
            {"delta_scale": DeltaScale()},
            ValueError,
            r"delta_scale applies to action_mode='delta' or 'residual' only",
        ),
        ({"action_mode": "delta", "delta_scale": "2 1 0.02"}, TypeError, r"delta_scale must be a DeltaScale"),
        (
            {"action_mode": "delta", "delta_scale": (2, 1)},
            ValueError,
            r"delta_scale needs 3 numbers \(x_px, y_px, theta_rad\), got 2",
        ),
        ({"action_mode": "residual", "delta_scale": {"x": 1}}, ValueError, r"delta_scale has unknown field"),
    ],
)
def test_bad_kwargs_are_clear_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make("BookPlace-v0", **kwargs)


@pytest.mark.parametrize("bad", [{"x_px": 0.0}, {"y_px": -1.0}, {"theta_rad": float("nan")}, {"x_px": "2"}])
def test_a_bad_delta_scale_is_a_clear_error(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=rf"DeltaScale\.{name} must be a finite number > 0"):
        DeltaScale(**bad)


def test_a_delta_scale_beyond_half_the_pose_limit_is_refused():
    with pytest.raises(ValueError, match=r"DeltaScale\.y_px must be at most 5000 px"):
        gym.make("BookPlace-v0", action_mode="residual", delta_scale=(1, 6000, 0.1))


def test_make_vec_env_rejects_bad_arguments():
    with pytest.raises(ValueError, match="num_envs must be an int >= 1, got 0"):
        make_vec_env(0)
    with pytest.raises(ValueError, match="vectorization_mode must be one of"):
        make_vec_env(2, vectorization_mode="threads")


def _rewards_of_single_envs(n_envs, n_steps, action, **kwargs):
    out = np.zeros((n_steps, n_envs))
    for i in range(n_envs):
        env = gym.make("BookPlace-v0", **kwargs)
        env.reset(seed=i)
        for t in range(n_steps):
            out[t, i] = env.step(action)[1]
            env.reset()
    return out


@pytest.mark.parametrize("make", ["registered", "registered sync", "registered async", "helper"])
def test_no_step_of_a_vector_env_pays_a_spurious_reset_reward(make):
    kwargs = {"reward_mode": "dense"}
    if make.startswith("registered"):
        mode = {"vectorization_mode": make.split()[1]} if " " in make else {}
        envs = gym.make_vec(bookshelf_env.VEC_ENV_ID, num_envs=2, **mode, **kwargs)
    else:
        envs = make_vec_env(2, **kwargs)
    action = np.zeros(12, dtype=np.float32)  # always a failure in absolute mode: never 0.0
    try:
        envs.reset(seed=0)
        rewards = []
        for _ in range(4):
            _, r, terminated, truncated, _ = envs.step(np.stack([action, action]))
            assert terminated.all() and not truncated.any(), "every step is a whole episode"
            rewards.append(r)
    finally:
        envs.close()
    rewards = np.array(rewards)
    assert np.all(rewards < -1.0) and np.all(rewards > FAILURE_REWARD)
    np.testing.assert_array_equal(rewards, _rewards_of_single_envs(2, 4, action, **kwargs))


def test_the_default_vector_autoreset_is_the_one_the_helper_avoids():
    envs = gym.make_vec("BookPlace-v0", num_envs=2, vectorization_mode="sync")
    try:
        envs.reset(seed=0)
        envs.step(np.zeros((2, 12), dtype=np.float32))
        _, rewards, terminated, *_ = envs.step(np.zeros((2, 12), dtype=np.float32))
        assert np.all(rewards == 0.0) and not terminated.any()  # the wasted reset step
    finally:
        envs.close()


def _rl_modes(*args: str) -> subprocess.CompletedProcess:
    """benchmarks/rl_modes.py run as a user runs it (no test imports a benchmark)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "rl_modes.py"), *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def test_the_rl_modes_benchmark_runs_and_writes_its_table(tmp_path):
    pytest.importorskip("stable_baselines3")
    done = _rl_modes(
        "--algos", "ppo", "--reward-modes", "dense", "--action-modes", "delta",
        "--timesteps", "64", "--n-eval", "2", "--out", str(tmp_path),
    )  # fmt: skip
    rows = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert [r["method"] for r in rows] == ["ppo"]
    assert "| constructive | — | — | — | — | 100 % |" in done.stdout
    assert "| ppo | dense | delta |" in done.stdout


@pytest.mark.slow  # 13 s, most of it importing stable-baselines3 in a fresh interpreter
def test_the_rl_modes_benchmark_passes_its_delta_scale_on(tmp_path):
    pytest.importorskip("stable_baselines3")
    _rl_modes(
        "--algos", "ppo", "--reward-modes", "sparse", "--action-modes", "delta", "--delta-scale", "2", "1",
        "0.02", "--timesteps", "64", "--n-eval", "1", "--out", str(tmp_path),
    )  # fmt: skip
    row = json.loads((tmp_path / "results.jsonl").read_text().splitlines()[-1])
    assert row["delta_scale"] == str(DeltaScale(2.0, 1.0, 0.02))
