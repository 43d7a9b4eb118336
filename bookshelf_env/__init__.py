"""bookshelf_env: the BookPlace world — instances, physics, the verifier and the Gymnasium env.

Importing this package registers ``BookPlace-v0`` (``gym.make("bookshelf_env:BookPlace-v0")``
imports it for you) and ``BookPlaceVec-v0``, the same env for ``gym.make_vec``, resetting on the
same step in either vectorization mode (``bookshelf_env.vector``; it is not for ``gym.make``). The
verifier with its ties settled (issue 14, once the id ``BookPlace-v1``) is
``gym.make("BookPlace-v0", tolerances="v1")``: one id, so Gymnasium never calls the documented
default out of date.
"""

import gymnasium as gym

from bookshelf_env.actions import RESIDUAL_SCALE, DeltaScale, action_to_placement, placement_to_action
from bookshelf_env.env import BookPlaceEnv
from bookshelf_env.generator import (
    TEST_SEED_OFFSET,
    GenerationError,
    GeneratorConfig,
    sample_instance,
    shelf_for,
)
from bookshelf_env.geometry import Book, Shelf
from bookshelf_env.instance import Instance
from bookshelf_env.physics import PhysicsConfig
from bookshelf_env.pool import InstancePool
from bookshelf_env.vector import make_vec_env
from bookshelf_env.verify import TOLERANCE_PRESETS, Tolerances, Verdict, Violation, verify

ENV_ID = "BookPlace-v0"
VEC_ENV_ID = "BookPlaceVec-v0"
# The label results carry when judged with Tolerances.v1() (evaluate.py --env v1). It was a
# registered id until issue 27 and is not one now: gym.make(ENV_ID, tolerances="v1") is that env.
ENV_ID_V1 = "BookPlace-v1"

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="bookshelf_env.env:BookPlaceEnv")
if VEC_ENV_ID not in gym.registry:
    # vector_kwargs in the spec reach gym.make_vec's sync and async modes alike; a vector entry point
    # reached only the default mode, and vectorization_mode="sync" / "async" reset on the next step
    gym.register(
        id=VEC_ENV_ID,
        entry_point="bookshelf_env.env:BookPlaceEnv",
        kwargs={"vector_kwargs": {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}},
    )

__all__ = [
    "ENV_ID",
    "ENV_ID_V1",
    "VEC_ENV_ID",
    "RESIDUAL_SCALE",
    "TOLERANCE_PRESETS",
    "DeltaScale",
    "TEST_SEED_OFFSET",
    "Book",
    "BookPlaceEnv",
    "GenerationError",
    "GeneratorConfig",
    "Instance",
    "InstancePool",
    "PhysicsConfig",
    "Shelf",
    "Tolerances",
    "Verdict",
    "Violation",
    "action_to_placement",
    "shelf_for",
    "placement_to_action",
    "sample_instance",
    "make_vec_env",
    "verify",
]
