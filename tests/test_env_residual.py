"""Issue 27: the residual action on a base placement, the improvement reward, the instance pool and
the SB3 / Farama conventions (is_success, plain kwargs, numeric infos, no "out of date" notice)."""

import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import bookshelf_env
from bookshelf_env import (
    RESIDUAL_SCALE,
    DeltaScale,
    GeneratorConfig,
    InstancePool,
    Shelf,
    Tolerances,
    sample_instance,
    verify,
)
from bookshelf_env.env import IMPROVEMENT_FAILURE_REWARD
from bookshelf_env.gap import constructive_placement
from solvers.result import SolveResult

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pool() -> InstancePool:
    return InstancePool.generate(range(8))


def _residual(**kwargs):
    return gym.make("BookPlace-v0", action_mode="residual", reward_mode="improvement", **kwargs)


# ---- the residual action ----


def test_the_residual_zero_action_is_the_constructive_placement_and_verifies(instances):
    env = _residual()
    for inst in instances[:60]:
        obs, _ = env.reset(options={"instance": inst})
        base = constructive_placement(inst)
        np.testing.assert_array_equal(env.unwrapped.base_placement, base)
        np.testing.assert_array_equal(obs[:17], inst.theta.astype(np.float32))
        np.testing.assert_array_equal(obs[17:], base.ravel().astype(np.float32))
        _, reward, terminated, truncated, info = env.step(np.zeros(12, dtype=np.float32))
        assert terminated and not truncated
        assert info["success"] and info["is_success"] and verify(inst, base).success
        np.testing.assert_array_equal(info["placement"], base)
        assert reward == 0.0 and info["cost"] == info["base_cost"]


def test_a_residual_action_moves_the_base_by_the_residual_scale(instances):
    env = gym.make("BookPlace-v0", action_mode="residual")
    assert env.unwrapped.delta_scale == RESIDUAL_SCALE == DeltaScale(2.0, 0.5, 0.02)
    assert env.observation_space.shape == (29,) and env.action_space.shape == (12,)
    inst = instances[2]
    env.reset(options={"instance": inst})
    action = np.zeros(12, dtype=np.float32)
    action[[0, 4, 11]] = (1.0, -0.5, 0.25)
    placed = env.step(action)[4]["placement"]
    expected = constructive_placement(inst).copy()
    expected[0, 0] += 2.0
    expected[1, 1] -= 0.25
    expected[3, 2] += 0.005
    np.testing.assert_allclose(placed, expected, rtol=0, atol=1e-12)


def test_a_residual_never_turns_a_lying_book_past_a_quarter_turn(instances):
    env = gym.make("BookPlace-v0", action_mode="residual")
    lying = next(i for i in instances if np.any(np.abs(i.stored_poses[:, 2]) > 1.5))
    env.reset(options={"instance": lying})
    placed = env.step(np.ones(12, dtype=np.float32))[4]["placement"]
    assert np.all(np.abs(placed[:, 2]) <= np.pi / 2)
    assert "upside_down" not in env.unwrapped.last_verdict.kinds()


def test_the_improvement_reward_pays_the_cost_saved_and_a_failure_minus_three(upright_scene):
    instance, gap = upright_scene  # the gap placement costs 0: move book 0 right by 2 px, verified
    env = gym.make("BookPlace-v0", reward_mode="improvement", action_mode="delta", delta_scale=(1, 1, 0.1))
    env.reset(options={"instance": instance})
    action = np.zeros(12, dtype=np.float32)
    action[0] = 0.5
    _, reward, *_, info = env.step(action)
    assert info["success"] and info["base_cost"] == 0.0
    assert reward == pytest.approx(-info["cost"] / 1000.0) and info["cost"] == pytest.approx(0.25)
    env.reset(options={"instance": instance})
    _, reward, *_, info = env.step(np.ones(12, dtype=np.float32))  # everything lifted and turned
    assert not info["success"] and reward == IMPROVEMENT_FAILURE_REWARD
    env.reset(options={"instance": instance})
    _, reward, *_, info = env.step(np.full(12, np.nan, dtype=np.float32))
    assert info["invalid_action"] and reward == IMPROVEMENT_FAILURE_REWARD


# ---- base policies ----


def test_a_base_policy_object_or_callable_gives_the_base(instances):
    inst = instances[4]
    before = inst.before_placement

    class Solver:
        def solve(self, instance):
            return SolveResult(True, before, None, "ok")

    for base in (Solver(), lambda instance: before):
        env = _residual(base_policy=base)
        env.reset(options={"instance": inst})
        np.testing.assert_array_equal(env.unwrapped.base_placement, before)
        info = env.step(np.zeros(12, dtype=np.float32))[4]
        assert not info["base_fallback"]
        assert info["success"] == verify(inst, before).success


def test_a_base_that_finds_nothing_falls_back_to_the_constructive_placement(instances):
    env = _residual(base_policy=lambda instance: None)
    env.reset(options={"instance": instances[0]})
    np.testing.assert_array_equal(env.unwrapped.base_placement, constructive_placement(instances[0]))
    assert env.step(np.zeros(12, dtype=np.float32))[4]["base_fallback"]


def test_bad_base_policies_are_clear_errors(instances):
    with pytest.raises(ValueError, match="base_policy applies to action_mode='residual' or reward_mode"):
        gym.make("BookPlace-v0", base_policy=lambda i: None)
    with pytest.raises(ValueError, match="the env knows only 'constructive' by name"):
        _residual(base_policy="knn_exact")
    with pytest.raises(TypeError, match="base_policy must be"):
        _residual(base_policy=3)
    env = _residual(base_policy=lambda instance: np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"a placement for N = 3 is a finite \(4, 3\) array"):
        env.reset(options={"instance": instances[0]})


def test_a_registered_base_policy_is_resolved_in_the_application_layer(instances):
    from bookplace.policies.base_placement import base_policy

    assert base_policy("constructive") == "constructive"
    with pytest.raises(ValueError, match="base policy 'knn_exact' is data-driven and was given no data"):
        base_policy("knn_exact")
    with pytest.raises(ValueError, match="unknown policy 'nope'"):
        base_policy("nope")
    env = _residual(base_policy=base_policy("mpcc_zero"))  # a registered solver policy as the base
    env.reset(options={"instance": instances[1]})
    assert env.unwrapped.base_placement.shape == (4, 3)


# ---- the instance pool ----


def test_a_pool_holds_the_instances_of_todays_seed_map(pool, tmp_path):
    loaded = InstancePool.load(pool.save(tmp_path / "pool"))
    assert loaded.seeds.tolist() == list(range(8))
    for seed, inst in zip(loaded.seeds.tolist(), loaded.instances, strict=True):
        assert inst == sample_instance(np.random.default_rng(seed), GeneratorConfig())
    plain = gym.make("BookPlace-v0")
    for source in (pool, tmp_path / "pool.npz", str(tmp_path / "pool.npz")):
        env = gym.make("BookPlace-v0", instance_pool=source)
        for seed in (0, 5, 7, 1_000_000):  # in the pool, and one it does not hold (generated)
            obs, _ = env.reset(seed=seed)
            want, _ = plain.reset(seed=seed)
            np.testing.assert_array_equal(obs, want)
            assert env.unwrapped.instance == plain.unwrapped.instance


def test_a_pool_env_draws_pool_entries_deterministically(pool):
    a, b = (gym.make("BookPlace-v0", instance_pool=pool, action_mode="residual") for _ in range(2))
    a.reset(seed=123)
    b.reset(seed=123)
    seen = set()
    for _ in range(30):
        oa, _ = a.reset()
        ob, _ = b.reset()
        np.testing.assert_array_equal(oa, ob)
        row = next(i for i, inst in enumerate(pool.instances) if inst is a.unwrapped.instance)
        np.testing.assert_array_equal(oa[:17], pool.thetas[row])
        seen.add(row)
    assert len(seen) > 3
    assert len(a.unwrapped._base_cache) == len(seen)  # each entry's base computed once


def test_an_int_pool_generates_the_first_seeds():
    env = gym.make("BookPlace-v0", instance_pool=3)
    assert env.unwrapped.pool.seeds.tolist() == [0, 1, 2]


def test_bad_pools_are_clear_errors(pool, tmp_path):
    path = pool.save(tmp_path / "n3.npz")
    with pytest.raises(ValueError, match="holds instances of N = 3 stored books; this env has n_books = 2"):
        gym.make("BookPlace-v0", n_books=2, instance_pool=path)
    with pytest.raises(FileNotFoundError, match=r"instance_pool file '.*missing.npz' does not exist"):
        gym.make("BookPlace-v0", instance_pool=tmp_path / "missing.npz")
    other = {"width_range": [10, 40], "max_tilt": 1.0}
    with pytest.raises(ValueError, match=r"another GeneratorConfig \(fields \['max_tilt'\] differ\)"):
        gym.make("BookPlace-v0", instance_pool=path, generator_config=other)
    junk = tmp_path / "junk.npz"
    np.savez(junk, seeds=np.arange(3))
    with pytest.raises(ValueError, match="is not an instance pool written by InstancePool.save"):
        gym.make("BookPlace-v0", instance_pool=junk)
    with pytest.raises(TypeError, match="instance_pool must be"):
        gym.make("BookPlace-v0", instance_pool=2.5)


# ---- conventions ----


def test_plain_tuples_and_dicts_equal_the_dataclasses():
    env = gym.make(
        "BookPlace-v0",
        action_mode="delta",
        delta_scale=[2, 1, 0.02],
        tolerances={"overlap_px": 0.5, "physics": {"iterations": 20}},
        generator_config={"width_range": [10, 40], "shelf": {"width": 176, "height": 110}},
    ).unwrapped
    assert env.delta_scale == DeltaScale(2, 1, 0.02)
    assert env.tolerances == Tolerances(overlap_px=0.5)
    assert env.generator_config == GeneratorConfig(shelf=Shelf(176, 110))
    assert gym.make(
        "BookPlace-v0", action_mode="residual", delta_scale={"x_px": 1}
    ).unwrapped.delta_scale == (DeltaScale(1.0, 10.0, 0.25))
    with pytest.raises(ValueError, match=r"tolerances has unknown field\(s\) \['overlap'\]"):
        gym.make("BookPlace-v0", tolerances={"overlap": 1})
    with pytest.raises(ValueError, match="n_books=3 disagrees with generator_config.n_books=4"):
        gym.make("BookPlace-v0", generator_config={"n_books": 4})


@pytest.mark.parametrize(
    "kwargs", [{}, {"action_mode": "residual", "reward_mode": "improvement"}, {"action_mode": "delta"}]
)
def test_infos_hold_numbers_and_arrays_that_vector_envs_stack(kwargs):
    envs = bookshelf_env.make_vec_env(2, **kwargs)
    try:
        _, reset_info = envs.reset(seed=0)
        assert reset_info == {}
        for _ in range(2):
            # same-step autoreset: the finished episodes' infos are under "final_info"
            info = envs.step(np.zeros((2, 12), dtype=np.float32))[4]["final_info"]
            for key in ("success", "is_success", "cost", "clipped", "invalid_action", "placement"):
                assert info[key].dtype != object and len(info[key]) == 2, key
            assert info["placement"].shape == (2, 4, 3)
            assert all(v.dtype != object for v in info.values())
            np.testing.assert_array_equal(info["success"], info["is_success"])
    finally:
        envs.close()


def test_a_plain_make_warns_nothing_even_under_w_error():
    code = (
        "import gymnasium as gym, bookshelf_env; gym.make('BookPlace-v0'); gym.make_vec('BookPlaceVec-v0', 2)"
    )
    done = subprocess.run(
        [sys.executable, "-W", "error", "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and done.stdout == "" and done.stderr == "", done.stderr
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym.make("BookPlace-v0")


def test_the_spec_has_no_step_limit_because_one_would_truncate_the_one_step_episode():
    assert gym.spec("BookPlace-v0").max_episode_steps is None
    limited = gym.wrappers.TimeLimit(gym.make("BookPlace-v0"), max_episode_steps=1)
    limited.reset(seed=0)
    *_, terminated, truncated, _ = limited.step(np.zeros(12, dtype=np.float32))
    assert terminated and truncated  # what registering max_episode_steps=1 would do to every episode
    env = gym.make("BookPlace-v0")
    env.reset(seed=0)
    assert env.step(np.zeros(12, dtype=np.float32))[2:4] == (True, False)


def test_sb3_eval_callback_logs_a_success_rate(tmp_path):
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(1)
    env = _residual(instance_pool=InstancePool.generate(range(4)))
    eval_env = Monitor(_residual())
    model = PPO("MlpPolicy", env, n_steps=16, batch_size=16, n_epochs=1, gamma=0.0, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path), ["csv"]))
    callback = EvalCallback(eval_env, n_eval_episodes=3, eval_freq=16, log_path=str(tmp_path), verbose=0)
    model.learn(total_timesteps=32, callback=callback)
    assert len(callback.evaluations_successes) == 2 and all(
        len(s) == 3 for s in callback.evaluations_successes
    )
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert "eval/success_rate" in header
