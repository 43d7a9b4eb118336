"""A registered policy, by name, as the base placement of the env's residual action mode.

The world (``bookshelf_env``) never imports the composition layer, so ``BookPlaceEnv`` takes the
base as an object (``base_policy=`` anything with ``solve(instance)``); the name is resolved here:

    from bookplace.policies.base_placement import base_policy
    base = base_policy("knn_exact", data=learners.dataset.load(DIR).solved(1000))
    env = gym.make("BookPlace-v0", action_mode="residual", base_policy=base)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bookplace.policies.registry import learner_artifact, make_policy, policy_spec

# the env's own rule: the same placement as make_policy("constructive"), without a solver around it
ENV_RULE = "constructive"


def base_policy(
    name: str,
    *,
    n_books: int = 3,
    data: Any = None,
    learner: Any = None,
    learner_path: str | Path | None = None,
    **options: Any,
) -> Any:
    """What to pass as ``base_policy=`` for the registered policy ``name``.

    ``"constructive"`` gives the string itself (the env computes that rule without a solver);
    any other name a policy from :func:`bookplace.make_policy`, with training data (``data``), a
    fitted ``learner`` or a saved one (``learner_path``) when it is data-driven.

    Raises:
        ValueError: an unknown name, or a data-driven policy given neither data nor a learner
            (the message names the policy and what to pass).
    """
    if name == ENV_RULE:
        return ENV_RULE
    spec = policy_spec(name)
    if learner_path is not None:
        if not spec.needs_data:
            raise ValueError(
                f"base policy {name!r} uses no learner; it was given learner_path={learner_path}"
            )
        learner = learner_artifact(name, learner_path, n_books)
    if spec.needs_data and data is None and learner is None:
        raise ValueError(
            f"base policy {name!r} is data-driven and was given no data: pass data= (solved training "
            "instances, learners.dataset.load(DIR).solved(1000)), learner= or learner_path= (a fitted "
            "learner saved by train.py fit)"
        )
    return make_policy(name, n_books=n_books, data=data, learner=learner, **options)
