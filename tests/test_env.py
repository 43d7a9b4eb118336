import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import bookshelf_env
from bookshelf_env import placement_to_action
from bookshelf_env.env import FAILURE_REWARD, action_to_placement
from solvers.constructive import constructive_placement


@pytest.mark.parametrize("tolerances", ["v0", "v1"])
def test_gymnasium_check_env_passes_without_warnings(tolerances):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gym.make included: no "out of date" notice any more
        env = gym.make("BookPlace-v0", render_mode="rgb_array", tolerances=tolerances).unwrapped
        check_env(env)


def test_stable_baselines3_check_env_passes_without_warnings():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make("BookPlace-v0")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(env, warn=True)


def test_the_env_is_reachable_by_module_path():
    env = gym.make("bookshelf_env:BookPlace-v0")
    assert env.observation_space.shape == (17,)
    assert env.action_space.shape == (12,)


def test_two_envs_with_the_same_seed_agree_step_by_step():
    a, b = gym.make("BookPlace-v0"), gym.make("BookPlace-v0")
    for seed in (0, 1):
        oa, _ = a.reset(seed=seed)
        ob, _ = b.reset(seed=seed)
        np.testing.assert_array_equal(oa, ob)
        instance = a.unwrapped.instance
        assert instance == b.unwrapped.instance
        action = placement_to_action(constructive_placement(instance), instance.shelf)
        ra, rb = a.step(action)[1], b.step(action)[1]
        assert ra == rb


def test_reset_accepts_an_instance_and_rejects_unknown_options(instances):
    env = gym.make("BookPlace-v0")
    obs, info = env.reset(options={"instance": instances[3].to_dict()})
    np.testing.assert_allclose(obs, instances[3].theta.astype(np.float32))
    assert info == {} and env.unwrapped.instance == instances[3]
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"instnace": instances[3]})


def test_success_pays_the_scaled_cost_and_failure_the_penalty(instances):
    env = gym.make("BookPlace-v0")
    inst = instances[5]
    env.reset(options={"instance": inst})
    _, reward, terminated, truncated, info = env.step(
        placement_to_action(constructive_placement(inst), inst.shelf)
    )
    assert terminated and not truncated and env.unwrapped.last_verdict.success
    assert info["success"] and info["is_success"] and info["cost"] == env.unwrapped.last_verdict.cost
    assert -1.0 <= reward <= 0.0
    env.reset(options={"instance": inst})
    _, reward, *_, info = env.step(np.zeros(12, dtype=np.float32))  # all books at one spot
    assert reward == FAILURE_REWARD and not info["success"] and not info["is_success"]
    assert "overlap" in env.unwrapped.last_verdict.kinds()


def test_step_before_reset_and_twice_are_errors():
    env = bookshelf_env.BookPlaceEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(12, dtype=np.float32))
    env.reset(seed=0)
    env.step(np.zeros(12, dtype=np.float32))
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(12, dtype=np.float32))


def test_a_wrongly_shaped_action_is_a_clear_error():
    env = bookshelf_env.BookPlaceEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(9, dtype=np.float32))


def test_action_and_placement_round_trip(instances):
    inst = instances[0]
    action = placement_to_action(inst.before_placement, inst.shelf)
    assert action.dtype == np.float32 and np.all(np.abs(action) <= 1)
    np.testing.assert_allclose(action_to_placement(action, inst.shelf, 3), inst.before_placement, atol=1e-4)


def test_render_marks_overlaps_and_moved_books(instances):
    env = gym.make("BookPlace-v0", render_mode="rgb_array")
    inst = instances[0]
    env.reset(options={"instance": inst})
    before = env.render()
    assert before.ndim == 3 and before.shape[2] == 3 and before.dtype == np.uint8
    env.step(np.zeros(12, dtype=np.float32))
    after = env.render()
    red = np.all(after == (220, 30, 30), axis=-1).sum()
    magenta = np.all(after == (200, 0, 200), axis=-1).sum()
    assert red > 0 and magenta > 0


@settings(max_examples=40, deadline=None)
@given(arrays(np.float32, (12,), elements=st.floats(width=32, allow_nan=True, allow_infinity=True)))
def test_step_never_crashes_on_any_action(action):
    env = bookshelf_env.BookPlaceEnv()
    env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated
    assert isinstance(reward, float) and np.isfinite(reward)
    if not np.all(np.isfinite(action)):
        assert reward == FAILURE_REWARD and env.last_verdict is None and info["invalid_action"]
    else:
        assert info["clipped"] == bool(np.any(np.abs(action) > 1))


@pytest.mark.parametrize("vectorization_mode", ["sync", "async"])
def test_vector_envs_reset_on_the_same_step(vectorization_mode):
    envs = gym.make_vec(
        "BookPlace-v0",
        num_envs=2,
        vectorization_mode=vectorization_mode,
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP},
    )
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape == (2, 17) and obs.dtype == np.float32
        for _ in range(2):
            new_obs, rewards, terminated, truncated, _ = envs.step(np.zeros((2, 12), dtype=np.float32))
            assert terminated.all() and not truncated.any()
            assert np.all(rewards == FAILURE_REWARD)
            assert not np.array_equal(new_obs, obs), "same-step autoreset returns the next episode's Θ"
            obs = new_obs
    finally:
        envs.close()


def test_a_numpy_integer_seed_resets_as_its_python_int():
    import gymnasium as gym

    env = gym.make("BookPlace-v0")
    first, _ = env.reset(seed=np.int64(5))
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(first, again)
