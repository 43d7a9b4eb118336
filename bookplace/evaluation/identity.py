"""A record's identity: a hash of everything besides its seed and data size that decides its answer.
A rerun into the same ``--out`` reuses a record only when its identity matches."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from typing import Any

from bookplace.evaluation.config import EvalConfig
from bookplace.evaluation.training import artifact_meta, training_dir
from bookplace.policies.registry import PolicySpec, takes_option
from bookshelf_env import Tolerances
from solvers.model import ModelConfig


def run_identity(args: EvalConfig, spec: PolicySpec) -> str:
    """A hash of what decides a record's answer besides its seed and data size: the policy's
    factory and learner, N, the verifier's tolerances, the env version and where the instances
    come from. A rerun into the same --out reuses a record only when its identity matches."""

    def name(target: Any) -> str | None:
        if target is None or isinstance(target, str):
            return target
        return f"{getattr(target, '__module__', '?')}:{getattr(target, '__qualname__', repr(target))}"

    what = {
        "method": spec.name,
        "factory": name(spec.factory),
        "learner": name(spec.learner),
        "n_books": args.n_books,
        "tolerances": asdict(Tolerances.preset(args.env)),
        "env": env_id(args.env),
        "instances": str(args.theta_file) if args.theta_file is not None else "seeds",
        "training_data": str(training_dir(args)) if spec.needs_data else None,
        "mpcc_strategy": args.mpcc_strategy if takes_option(spec.name, "mpcc_strategy") else None,
        "model": asdict(ModelConfig.profile(args.model)),
    }
    if args.learner_path is not None and spec.needs_data:  # a given artifact: its arrays decide
        what["training_data"] = None
        what["learner_artifact"] = artifact_meta(args)["arrays_sha256"]
    blob = json.dumps(what, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def env_id(version: str) -> str:
    """The env id whose verifier a ``--env`` version names ("v0" -> "BookPlace-v0")."""
    from bookshelf_env import ENV_ID, ENV_ID_V1

    return {"v0": ENV_ID, "v1": ENV_ID_V1}[version]
