"""Vector BookPlace envs that reset on the same step (every step is a whole episode).

Gymnasium's default autoreset (next step) spends every other step of a one-step env on a reset
that pays 0.0 and is not an episode. ``make_vec_env`` and the registered ``BookPlaceVec-v0``
(``gym.make_vec("BookPlaceVec-v0", n, vectorization_mode="sync" | "async", **env_kwargs)``) reset
on the same step (``AutoresetMode.SAME_STEP``). BookPlaceVec-v0's spec carries that as its
``vector_kwargs``, which therefore replace any given to ``gym.make_vec``: for other vector
arguments use ``make_vec_env`` or ``gym.make_vec("BookPlace-v0", ..., vector_kwargs=...)``. Until
issue 27 the id had a vector entry point instead, which only the default mode reached: an explicit
``vectorization_mode`` then reset on the next step, and half its steps were no episodes.
With an ``instance_pool``, pass one ``InstancePool`` (or a path): each copy then looks instances up
instead of generating them (an async copy receives the pool pickled in memory, never on disk).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

VECTORIZATION_MODES = ("sync", "async")
ENV_IDS = ("BookPlace-v0",)


def make_vec_env(
    num_envs: int,
    vectorization_mode: str = "sync",
    autoreset_mode: gym.vector.AutoresetMode = gym.vector.AutoresetMode.SAME_STEP,
    env_id: str = "BookPlace-v0",
    **env_kwargs: Any,
) -> gym.vector.VectorEnv:
    """``num_envs`` copies of ``env_id`` (built with ``env_kwargs``), same-step autoreset.

    Raises:
        ValueError: ``num_envs`` is not a positive int, an unknown vectorization mode or env id.
    """
    if env_id not in ENV_IDS:
        hint = " (BookPlace-v1 is now BookPlace-v0 with tolerances='v1')" if env_id == "BookPlace-v1" else ""
        raise ValueError(f"env_id must be one of {ENV_IDS}, got {env_id!r}{hint}")
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
    if vectorization_mode not in VECTORIZATION_MODES:
        raise ValueError(
            f"vectorization_mode must be one of {VECTORIZATION_MODES}, got {vectorization_mode!r}"
        )
    return gym.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode=vectorization_mode,
        vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode(autoreset_mode)},
        **env_kwargs,
    )
