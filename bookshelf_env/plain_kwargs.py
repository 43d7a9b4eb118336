"""The env's config kwargs from plain values: tuples, lists and dicts (what YAML and JSON give, e.g.
rl-zoo's hyperparameter files) as well as the frozen dataclasses themselves.

    gym.make("BookPlace-v0", tolerances={"overlap_px": 0.5}, generator_config={"width_range": [10, 30]})

(``delta_scale=(2, 1, 0.02)`` is read by ``bookshelf_env.actions.as_delta_scale``.)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

from bookshelf_env.generator import GeneratorConfig
from bookshelf_env.geometry import Shelf
from bookshelf_env.physics import PhysicsConfig
from bookshelf_env.verify import Tolerances

T = TypeVar("T")

# fields that hold a dataclass themselves, so a nested dict is built into it
_NESTED: dict[type, dict[str, type]] = {
    GeneratorConfig: {"shelf": Shelf, "physics": PhysicsConfig},
    Tolerances: {"physics": PhysicsConfig},
}


def from_plain(cls: type[T], value: Any, kwarg: str) -> T:
    """``value`` as a ``cls``: the dataclass itself, or a dict of its fields (nested dicts for nested
    dataclasses, lists for tuples).

    Raises:
        ValueError: a dict with unknown keys (named, with the accepted ones) or bad values.
        TypeError: anything else.
    """
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise TypeError(
            f"{kwarg} must be a {cls.__name__} or a dict of its fields, got {type(value).__name__}"
        )
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(value) - set(names))
    if unknown:
        raise ValueError(f"{kwarg} has unknown field(s) {unknown}; {cls.__name__} takes {names}")
    fields: dict[str, Any] = {}
    for key, item in value.items():
        nested = _NESTED.get(cls, {}).get(key)
        if nested is not None and isinstance(item, Mapping):
            item = from_plain(nested, item, f"{kwarg}[{key!r}]")
        elif isinstance(item, list):
            item = tuple(item)
        fields[key] = item
    try:
        return cls(**fields)
    except TypeError as e:
        raise ValueError(f"{kwarg}: {e}") from e


def as_tolerances(value: Any) -> Tolerances:
    """:class:`Tolerances` from None (v0's), a preset's name (``"v0"``, ``"v1"``), itself or a dict."""
    if value is None:
        return Tolerances()
    if isinstance(value, str):
        return Tolerances.preset(value)
    if isinstance(value, Tolerances | Mapping):
        return from_plain(Tolerances, value, "tolerances")
    raise TypeError(
        "tolerances must be a Tolerances, a preset name, a dict of its fields or None, "
        f"got {type(value).__name__}"
    )


def as_generator_config(value: Any, n_books: int) -> GeneratorConfig:
    """A :class:`GeneratorConfig` for N = ``n_books`` from None, itself or a dict of its fields (a dict
    without ``n_books`` takes the env's).

    Raises:
        ValueError: its ``n_books`` disagrees with the env's.
    """
    if value is None:
        return GeneratorConfig(n_books=n_books)
    if isinstance(value, Mapping) and "n_books" not in value:
        value = {**value, "n_books": n_books}
    config = from_plain(GeneratorConfig, value, "generator_config")
    if config.n_books != n_books:
        raise ValueError(f"n_books={n_books} disagrees with generator_config.n_books={config.n_books}")
    return config
