"""A chunk of a sweep's work, where it runs (this process, a worker process or a Ray worker): the
policy it needs, built once per process, and the records it makes."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from bookplace.evaluation.config import EvalConfig
from bookplace.evaluation.identity import distribution_id, env_id
from bookplace.evaluation.records import record
from bookplace.evaluation.training import trained_learner, training_data, training_fingerprint
from bookplace.policies.registry import (
    PolicySpec,
    add_spec,
    available_policies,
    fitted_learner,
    learner_cache,
    make_policy,
    policy_spec,
    takes_option,
)
from bookshelf_env import Instance, Tolerances

CHUNK = 5  # instances per unit of work: the granularity of progress and of resuming
# per process: each (method, size, run identity) is built once; the identity keeps a policy of
# another N, training set, strategy, artifact or factory from being reused by a later call
_POLICIES: dict[tuple[str, int, str], Any] = {}


def policy_for(args: EvalConfig, method: str, size: int, identity: str):
    """The method's policy for ``size``, built once per process and run ``identity`` (run_identity,
    computed once by the caller); slow learners are cached on disk."""
    make = lambda: build_policy(args, method, learner_for(args, method, size))  # noqa: E731
    return cached_policy((method, size, identity), make)[0]


def cached_policy(key: tuple[str, int, str], make: Callable[[], Any]) -> tuple[Any, bool]:
    """The policy this process keeps under ``key`` (method, size, identity), made by ``make`` when it
    has none yet; and whether it was made now."""
    made = key not in _POLICIES
    if made:
        _POLICIES[key] = make()
    return _POLICIES[key], made


def learner_for(args: EvalConfig, method: str, size: int) -> Any:
    """The fitted learner of ``method`` at data size ``size`` (None for a method without one): the
    ``--learner-path`` artifact, or fitted on the cached training rows (slow learners loaded from,
    or saved to, their cache)."""
    spec = policy_spec(method)
    if spec.needs_data and args.learner_path is not None:
        return trained_learner(args, method)
    if not spec.needs_data:
        return None
    # a cached artifact of these very training rows (its folder is named by their fingerprint)
    # is loaded, an old pickle one refitted, never read; the paper's MPCC labels keep the
    # cache folder they always had, other labels get their own
    root = args.data_dir / "learners" / ("" if args.label == "mpcc" else args.label)
    path = learner_cache(method, root, args.n_books, size, training_fingerprint(args, size))
    data = lambda: training_data(args, size)  # noqa: E731 (labelled only when a fit is needed)
    return fitted_learner(method, data, path, n_books=args.n_books, refit_legacy=True)


def build_policy(args: EvalConfig, method: str, learner: Any) -> Any:
    """The policy of ``method`` around ``learner`` with the run's model rows and MPCC strategy."""
    options = {}
    if args.mpcc_strategy and takes_option(method, "mpcc_strategy"):
        options["mpcc_strategy"] = args.mpcc_strategy
    return make_policy(method, n_books=args.n_books, learner=learner, model=args.model, **options)


Job = tuple[EvalConfig, PolicySpec, int, list[tuple[int, dict]], str]  # args, spec, size, items, identity


def solve_items(job: Job, policy: Any) -> list[dict]:
    """The records of a job's instances, each solved by ``policy`` and judged by the run's verifier."""
    args, spec, size, items, identity = job
    tolerances = Tolerances.preset(args.env)
    distribution = distribution_id(args)
    out = []
    for seed, inst_dict in items:
        inst = Instance.from_dict(inst_dict)
        rec = record(spec.name, size, seed, inst, policy.solve(inst), spec.solver, tolerances)
        if args.learner_path is not None and spec.needs_data:
            rec["learner_path"] = str(args.learner_path)
        label = args.label if spec.needs_data else None  # the training labels' source
        out.append(
            {
                **rec,
                "model": args.model,
                "env": env_id(args.env),
                "distribution": distribution,
                "label": label,
                "identity": identity,
            }
        )
    return out


def run_chunk(job: Job) -> list[dict]:
    args, spec, size, _, identity = job
    if spec.name not in available_policies():
        add_spec(spec)  # a worker process learns an entry registered by import path in the parent
    return solve_items(job, policy_for(args, spec.name, size, identity))
