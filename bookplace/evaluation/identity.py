"""A record's identity: a hash of everything besides its seed and data size that decides its answer,
solver settings included. A rerun into the same ``--out`` reuses a record only when its identity
matches; the inputs of every identity a run used are kept beside its records
(``identities.json``), so a rerun that recomputes says which setting changed."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from typing import Any

from bookplace.evaluation.config import EvalConfig
from bookplace.evaluation.training import artifact_meta, theta_file_sha256, training_dir, training_fingerprint
from bookplace.policies.composites import structure
from bookplace.policies.registry import PolicySpec, make_learner, make_policy, takes_option
from bookshelf_env import Tolerances
from bookshelf_env.distributions import test_distribution
from solvers.model import ModelConfig


def identity_inputs(args: EvalConfig, spec: PolicySpec, size: int = 0) -> dict[str, Any]:
    """What decides a record's answer besides its seed: the policy's factory and learner, N, the
    verifier's tolerances, the env version, the instances (their test distribution, a Θ file by its
    contents), the training
    data of ``size`` (their folder and a fingerprint of the rows used; a given artifact by its arrays'
    checksum), and the structure of the policy (every solver's settings and model rows, the
    candidate loop's k, stop rule and ranking: :func:`bookplace.policies.composites.structure`), so
    a changed solver default, an edited Θ file or other training rows make a new identity."""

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
        "instances": instances_id(args),
        "training_data": str(training_dir(args)) if spec.needs_data else None,
        "training_rows": None,
        "mpcc_strategy": args.mpcc_strategy if takes_option(spec.name, "mpcc_strategy") else None,
        "model": asdict(ModelConfig.profile(args.model)),
        "structure": policy_structure(args, spec),
    }
    if args.learner_path is not None and spec.needs_data:  # a given artifact: its arrays decide
        what["training_data"] = None
        what["learner_artifact"] = artifact_meta(args)["arrays_sha256"]
    elif spec.needs_data:
        what["training_rows"] = training_fingerprint(args, size)
    return json.loads(json.dumps(what, sort_keys=True, default=str))


def instances_id(args: EvalConfig) -> str:
    """What the test instances are: the paper's seeds ("seeds", as before distributions had names),
    another distribution's seeds ("seeds:wide@v1"), or a Θ file by its contents."""
    if args.theta_file is not None:
        return f"{args.theta_file}:{theta_file_sha256(args)}"
    if args.distribution == "paper":
        return "seeds"
    return f"seeds:{test_distribution(args.distribution).id}"


def distribution_id(args: EvalConfig) -> str | None:
    """The versioned test distribution a run's records were drawn from (None: a Θ file's rows)."""
    return None if args.theta_file is not None else test_distribution(args.distribution).id


def policy_structure(args: EvalConfig, spec: PolicySpec) -> dict[str, Any]:
    """The structure of ``spec``'s policy as the sweep builds it (an unfitted learner stands in for the
    trained one: the training data are an input of their own); a factory that cannot be built
    so is named by the error, which then is part of the identity."""
    options = {}
    if args.mpcc_strategy and takes_option(spec.name, "mpcc_strategy"):
        options["mpcc_strategy"] = args.mpcc_strategy
    try:
        learner = make_learner(spec.name) if spec.needs_data else None
        policy = make_policy(spec.name, n_books=args.n_books, learner=learner, model=args.model, **options)
    except (ValueError, TypeError, AttributeError) as e:
        return {"unbuilt": f"{type(e).__name__}: {e}"}
    return structure(policy)


def run_identity(args: EvalConfig, spec: PolicySpec, size: int = 0) -> str:
    """A hash of :func:`identity_inputs`: a rerun into the same --out reuses a record only when its
    identity matches."""
    return identity_hash(identity_inputs(args, spec, size))


def identity_hash(inputs: dict[str, Any]) -> str:
    blob = json.dumps(inputs, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def changed_inputs(old: dict[str, Any], new: dict[str, Any], prefix: str = "") -> list[str]:
    """The dotted paths where two identities' inputs differ (e.g. ``structure.parts.0.settings.tol``)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new)):
            out += changed_inputs(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [
            p
            for i, (a, b) in enumerate(zip(old, new, strict=True))
            for p in changed_inputs(a, b, f"{prefix}{i}.")
        ]
    return [] if old == new else [prefix.rstrip(".")]


def env_id(version: str) -> str:
    """The env id whose verifier a ``--env`` version names ("v0" -> "BookPlace-v0")."""
    from bookshelf_env import ENV_ID, ENV_ID_V1

    return {"v0": ENV_ID, "v1": ENV_ID_V1}[version]
