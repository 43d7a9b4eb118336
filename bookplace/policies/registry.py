"""Policies by name: ``make_policy(name)``, ``available_policies()``, ``register_policy(name, factory)``.

A policy is a :class:`~bookplace.policies.solver_policy.SolverPolicy` (or anything with ``solve(instance)``
and ``predict(obs)``) built by a factory, a callable
``factory(*, n_books, data, learner, **options) -> policy``. A factory may be given as an import
path string ``"package.module:function"``: it is resolved when the policy is made, so the
registration can be carried to worker processes (``evaluate.py --jobs 2``) as plain data, where a
callable registered in one process is unknown to the others.

Every built-in entry (:mod:`bookplace.policies.pipelines`) carries a one-line description, whether it needs
training data or the before-scene, and the paper's Table I figures where the paper has them.
"""

from __future__ import annotations

import importlib
import inspect
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bookplace.policies.composites import solver_leaves
from bookshelf_env.generator import shelf_for
from solvers.model import ModelConfig

PaperRow = tuple[
    str, str, str, str, str
]  # the paper's (success, avg time, max time, avg objective, avg trials)
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_PATH = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_][\w.]*$")


@dataclass(frozen=True)
class PolicySpec:
    """A registry entry: how to build a policy, what it needs, and what the paper reported for it."""

    name: str  # short lowercase id, e.g. "knn_mpcc"
    factory: str | Callable[..., Any]  # "package.module:function" or a callable (see module docstring)
    description: str = ""  # one line
    needs_data: bool = False  # needs training data (``data=``) or a fitted ``learner=``
    needs_before_scene: bool = False  # reads privileged information Θ does not carry
    learner: str | Callable[[], Any] | None = None  # unfitted-learner factory of a data-driven policy
    cache: str | None = None  # artifact tag: slow-to-fit learners are saved under <data dir>/learners/
    label: str = ""  # the paper's method column (Table I)
    note: str = ""  # the paper's note column
    solver: str = ""  # the backend(s) doing the work here
    paper: Mapping[int, PaperRow] = field(default_factory=dict)  # data size -> the paper's row

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise ValueError(f"policy names are short lowercase ids like 'knn_mpcc', got {self.name!r}")
        for attr in ("factory", "learner"):
            value = getattr(self, attr)
            if value is None and attr == "learner":
                continue
            if isinstance(value, str):
                if not _PATH.match(value):
                    raise ValueError(
                        f"PolicySpec.{attr} of {self.name!r} must be a callable or an import path "
                        f"'package.module:function', got {value!r}"
                    )
            elif not callable(value):
                raise ValueError(f"PolicySpec.{attr} of {self.name!r} must be callable, got {value!r}")
        if self.needs_data and self.learner is None:
            raise ValueError(f"policy {self.name!r} needs data, so it needs a learner factory")

    @property
    def portable(self) -> bool:
        """True when the entry can be carried to another process (import paths, or importable callables)."""
        return all(_importable(v) for v in (self.factory, self.learner) if v is not None)


_REGISTRY: dict[str, PolicySpec] = {}


def resolve(target: str | Callable[..., Any]) -> Callable[..., Any]:
    """The callable behind an import path ``"package.module:attribute"`` (or the callable itself)."""
    if callable(target):
        return target
    module_name, _, attr = target.partition(":")
    try:
        obj: Any = importlib.import_module(module_name)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"cannot import {target!r}: {e}") from e
    if not callable(obj):
        raise ValueError(f"{target!r} is not callable")
    return obj


def _importable(target: str | Callable[..., Any]) -> bool:
    if isinstance(target, str):
        return True
    module, qualname = getattr(target, "__module__", None), getattr(target, "__qualname__", "")
    return bool(module) and module != "__main__" and "<" not in qualname


def register_policy(
    name: str,
    factory: str | Callable[..., Any],
    *,
    overwrite: bool = False,
    **spec: Any,
) -> PolicySpec:
    """Add a policy under ``name``; ``spec`` takes the other :class:`PolicySpec` fields.

    Give ``factory`` (and ``learner``) as import paths ``"package.module:function"`` for the entry
    to work in worker processes (``evaluate.py --jobs 2``).
    """
    _load_builtins()
    entry = PolicySpec(name, factory, **spec)
    if name in _REGISTRY and not overwrite and _REGISTRY[name] != entry:
        raise ValueError(f"policy {name!r} is already registered (pass overwrite=True to replace it)")
    _REGISTRY[name] = entry
    return entry


def add_spec(entry: PolicySpec) -> None:
    """Register a whole :class:`PolicySpec` as it is (how worker processes learn an entry)."""
    _load_builtins()
    _REGISTRY[entry.name] = entry


_BUILTINS_LOADED: list[bool] = []


def _load_builtins() -> None:
    """Put the built-in entries first in the registry, once."""
    if _BUILTINS_LOADED:
        return
    from bookplace.policies.builtins import BUILTINS

    user = dict(_REGISTRY)
    _REGISTRY.clear()
    for entry in BUILTINS:
        _REGISTRY[entry["name"]] = PolicySpec(**entry)
    _REGISTRY.update(user)
    _BUILTINS_LOADED.append(True)


def policy_spec(name: str) -> PolicySpec:
    """The registry entry of ``name``; raises ValueError naming the available ones."""
    _load_builtins()
    if name not in _REGISTRY:
        raise ValueError(f"unknown policy {name!r}; available: {', '.join(available_policies())}")
    return _REGISTRY[name]


def available_policies() -> list[str]:
    """Every registered name, built-ins first in the paper's Table I order, then user entries."""
    _load_builtins()
    return list(_REGISTRY)


def describe_policies() -> str:
    """A markdown table: name, description, and what each policy needs."""
    lines = ["| policy | what | needs |", "|---|---|---|"]
    for name in available_policies():
        spec = _REGISTRY[name]
        needs = "training data" if spec.needs_data else "the before-scene" if spec.needs_before_scene else "Θ"
        lines.append(f"| `{name}` | {spec.description} | {needs} |")
    return "\n".join(lines)


def make_learner(name: str) -> Any:
    """A fresh, unfitted learner of the data-driven policy ``name``."""
    spec = policy_spec(name)
    if spec.learner is None:
        raise ValueError(f"policy {name!r} uses no learner")
    return resolve(spec.learner)()


def fitted_learner(
    name: str, data: Any, path: str | Path | None = None, n_books: int = 3, refit_legacy: bool = False
) -> Any:
    """The learner of ``name`` fitted on ``data``; with ``path``, loaded from there or fitted and saved there.

    ``data`` may be a zero-argument callable that returns the training set: it is called only when a
    fit is needed, so a cached artifact costs no labelling. A learner that trains with checkpoints
    (``fit_to``, CoCo) resumes an interrupted fit at ``path``, and one saved unfinished (an epoch
    budget) when ``data`` is given. An artifact of the old pickle format
    is never read: it raises ``LegacyArtifactError``, or with ``refit_legacy`` (a cache, like
    evaluate.py's) is fitted anew from ``data`` and replaced.
    """
    from learners.base import LegacyArtifactError

    def training_set() -> Any:
        return data() if callable(data) else data

    learner = make_learner(name)
    if path is None:
        return learner.fit(training_set())
    path = Path(path)
    if (path / "meta.json").exists():
        try:
            loaded = type(learner).load(path, n_books=n_books)
        except LegacyArtifactError:
            if not refit_legacy or data is None:
                raise
            print(f"{path} holds an old-format (pickle) learner, which is not read: fitting it anew")
        else:
            if getattr(loaded, "finished_", True) or data is None:
                return loaded
            # a fit that ended on an epoch budget (train.py fit --epochs-this-call): finish it
            print(f"{path} holds an unfinished fit: resuming it from its checkpoint")
    train = training_set()
    if train is None:
        raise ValueError(f"no learner artifact in {path} and no training data to fit one")
    if hasattr(learner, "fit_to"):
        return learner.fit_to(path, train, True)
    learner.fit(train)
    learner.save(path)
    return learner


def learner_cache(
    name: str, root: str | Path, n_books: int, size: int, data: str | None = None
) -> Path | None:
    """Where a slow-to-fit learner of ``name`` (``PolicySpec.cache``) is kept under ``root``; None
    for learners that are fitted afresh each time (KNN). ``data``, a fingerprint of the training rows
    (:func:`bookplace.evaluation.training.training_fingerprint`), is part of the folder's name, so a
    learner fitted on other data is never taken for this one."""
    spec = policy_spec(name)
    if spec.cache is None:
        return None
    return Path(root) / (f"{spec.cache}_n{n_books}_{size}" + (f"_{data[:12]}" if data else ""))


def make_policy(
    name: str,
    *,
    n_books: int = 3,
    data: Any = None,
    learner: Any = None,
    model: str | ModelConfig = "paper",
    **options: Any,
) -> Any:
    """The policy registered as ``name`` for shelves of N = ``n_books`` stored books.

    Args:
        name: a name from :func:`available_policies`.
        n_books: N; the shelf (which Θ does not carry) is derived from it.
        data: training data of a data-driven policy (``learners.dataset.Dataset``,
            ``learners.base.ArrayData``, or anything with ``theta`` and ``x``/``binaries``).
        learner: an already fitted learner instead of ``data`` (e.g. ``KNNProposer.load(path)``).
        model: the MIBLP's rows every solver of the policy uses: a profile name of
            ``solvers.model.MODEL_PROFILES`` (``"paper"``, the paper's rows; ``"physical"``, real
            lean contacts, friction and a centre-of-mass margin) or a ``ModelConfig``.
        options: passed to the factory (e.g. ``k=5``).

    Raises:
        ValueError: an unknown name, a data-driven policy without data or learner, bad options.
    """
    spec = policy_spec(name)
    try:  # every factory derives its shelf from N: refuse an N it has none for before one sizes anything
        shelf_for(n_books)
    except ValueError:
        raise ValueError(
            f"n_books must be an int in 1..8 (the N the generator has shelves for), got {n_books!r}"
        ) from None
    if spec.needs_data and data is None and learner is None:
        raise ValueError(
            f"policy {name!r} is data-driven: pass data= (solved training instances, e.g. "
            "learners.dataset.load(DIR).solved(1000)) or learner= (a fitted learner)"
        )
    if spec.needs_data and learner is None:
        learner = fitted_learner(name, data)
    factory = resolve(spec.factory)
    try:
        inspect.signature(factory).bind(n_books=n_books, data=data, learner=learner, **options)
    except TypeError as e:
        raise ValueError(f"policy {name!r} does not take the options {sorted(options)}: {e}") from e
    config = model if isinstance(model, ModelConfig) else ModelConfig.profile(model)
    policy = factory(n_books=n_books, data=data, learner=learner, **options)
    if config != ModelConfig():
        use_model(policy, config)
    return policy


def use_model(policy: Any, config: ModelConfig) -> Any:
    """Give every solver leaf of a freshly built ``policy`` the model constants ``config``.

    Leaves build their structures on first use, keyed by N and the shelf, so this must come before
    the policy's first solve.
    """
    for leaf in solver_leaves(policy):
        leaf.model_config = config
    return policy


def takes_option(name: str, option: str) -> bool:
    """Whether the factory of policy ``name`` takes the keyword ``option`` (e.g. ``"mpcc_strategy"``)."""
    params = inspect.signature(resolve(policy_spec(name).factory)).parameters
    return option in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


# settings that decide what a learner's candidates are (not how well it was trained): an artifact
# whose value differs from the method's own learner would hand the method candidates it cannot use
_CANDIDATE_SETTINGS = ("target", "duals", "strategy")


def learner_artifact(name: str, path: str | Path, n_books: int) -> Any:
    """The learner saved at ``path`` (``train.py fit``, ``learner.save``), checked to fit policy ``name``.

    Settings that only change the training (hidden units, seed, epochs) may differ from the
    method's own learner; the learner kind, N and what a candidate is (``target``, ``duals``,
    ``strategy``) must match.

    Raises:
        FileNotFoundError: no artifact in ``path``.
        learners.base.ArtifactError: another learner kind or N, what a candidate is differs, or the
            artifact is old, damaged or malformed; the message names the artifact and the method.
    """
    from dataclasses import asdict, is_dataclass

    from learners.base import ArtifactError

    fresh = make_learner(name)
    try:
        learner = type(fresh).load(Path(path), n_books=n_books)
    except ArtifactError as e:
        raise type(e)(f"policy {name!r} cannot use the learner artifact {path}: {e}") from e
    mine = asdict(fresh.config) if is_dataclass(getattr(fresh, "config", None)) else {}
    theirs = asdict(learner.config) if is_dataclass(getattr(learner, "config", None)) else {}
    bad = {k: (theirs[k], mine[k]) for k in _CANDIDATE_SETTINGS if k in mine and theirs.get(k) != mine[k]}
    if bad:
        said = ", ".join(f"{k}={got!r} where {name!r} needs {k}={want!r}" for k, (got, want) in bad.items())
        raise ArtifactError(
            f"the learner artifact {path} does not fit policy {name!r}: it has {said} "
            f"(refit it with train.py fit for that setting, or choose the method it was fitted for)"
        )
    return learner
