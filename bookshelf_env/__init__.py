"""bookshelf_env: the BookPlace world — instances, physics, the verifier and the Gymnasium env.

Importing this package registers ``BookPlace-v0`` and ``BookPlace-v1`` (v0 with the verifier's
ties settled, ``Tolerances.v1()``); ``gym.make("bookshelf_env:BookPlace-v1")`` imports it for you.
``BookPlaceVec-v0`` and ``BookPlaceVec-v1`` are the same envs whose ``gym.make_vec`` resets on the
same step (``bookshelf_env.vector``).
"""

import warnings

import gymnasium as gym

from bookshelf_env.env import BookPlaceEnv, DeltaScale, action_to_placement, placement_to_action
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
from bookshelf_env.vector import make_vec_env
from bookshelf_env.verify import TOLERANCE_PRESETS, Tolerances, Verdict, Violation, verify

ENV_ID = "BookPlace-v0"
VEC_ENV_ID = "BookPlaceVec-v0"
ENV_ID_V1 = "BookPlace-v1"
VEC_ENV_ID_V1 = "BookPlaceVec-v1"

# BookPlace-v0 stays a supported version (the paper's setting, reproducible), not an outdated one:
# silence gymnasium's "out of date" notice for the v0 ids, and only for them.
warnings.filterwarnings(
    "ignore", message=r".*The environment BookPlace(Vec)?-v0 is out of date", category=DeprecationWarning
)

if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="bookshelf_env.env:BookPlaceEnv")
if VEC_ENV_ID not in gym.registry:
    gym.register(
        id=VEC_ENV_ID,
        entry_point="bookshelf_env.env:BookPlaceEnv",
        vector_entry_point="bookshelf_env.vector:make_vec_env",
    )
if ENV_ID_V1 not in gym.registry:
    gym.register(id=ENV_ID_V1, entry_point="bookshelf_env.env:BookPlaceEnv", kwargs={"tolerances": "v1"})
if VEC_ENV_ID_V1 not in gym.registry:
    gym.register(
        id=VEC_ENV_ID_V1,
        entry_point="bookshelf_env.env:BookPlaceEnv",
        vector_entry_point="bookshelf_env.vector:make_vec_env_v1",
        kwargs={"tolerances": "v1"},
    )

__all__ = [
    "ENV_ID",
    "ENV_ID_V1",
    "VEC_ENV_ID",
    "VEC_ENV_ID_V1",
    "TOLERANCE_PRESETS",
    "DeltaScale",
    "TEST_SEED_OFFSET",
    "Book",
    "BookPlaceEnv",
    "GenerationError",
    "GeneratorConfig",
    "Instance",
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
