"""What every warm-start learner is: fit on solved instances, propose ranked candidates for a Θ.

MIPLearn's split: a learner predicts (``propose``); what is done with a candidate (warm-start an
NLP, fix the binaries of a QP) belongs to the solver and ``SolverPolicy``.

A training set is anything with the arrays ``theta`` (n, 5N+2) and, per the learner's target,
``x`` (n, d) continuous solutions or ``binaries`` (n, b) binary vectors, as attributes or as
``data["theta"]`` columns; row i of each belongs to the same solved instance.
``learners.dataset`` provides one; plain numpy works too (:class:`ArrayData`).
"""

from __future__ import annotations

import json
import pickle
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

ARTIFACT_FORMAT = 1  # bump when a saved learner's layout changes


@runtime_checkable
class Proposer(Protocol):
    """Θ in, up to k ranked candidates out (best first)."""

    def fit(self, data: Any) -> Proposer: ...

    def propose(self, theta: np.ndarray, k: int) -> list[np.ndarray]: ...


@dataclass(frozen=True)
class ArrayData:
    """A training set from plain arrays."""

    theta: np.ndarray
    x: np.ndarray | None = None
    binaries: np.ndarray | None = None
    lam_x: np.ndarray | None = None  # the MPCC multipliers of x's bounds (primal-dual starts)
    lam_g: np.ndarray | None = None  # ... and of its constraint rows
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ArtifactMeta:
    """What a saved learner was made from; loading checks it."""

    learner: str
    target: str
    n_books: int
    data_size: int
    format: int = ARTIFACT_FORMAT
    settings: dict[str, Any] = field(default_factory=dict)


def _column(data: Any, name: str) -> Any:
    """``data.name``, or ``data[name]`` for column containers such as ``learners.dataset.Dataset``."""
    value = getattr(data, name, None)
    if value is None:
        try:
            value = data[name]
        except (KeyError, TypeError, IndexError):
            value = None
    return value


def training_arrays(data: Any, target: str) -> tuple[np.ndarray, np.ndarray]:
    """(Θ, targets) from a training set, validated; ``target`` is "x" or "binaries"."""
    if target not in ("x", "binaries"):
        raise ValueError(f"target must be 'x' (continuous solutions) or 'binaries', got {target!r}")
    theta, values = _column(data, "theta"), _column(data, target)
    if theta is None or values is None or np.ndim(theta) != 2:
        raise ValueError(f"training data needs a 2-D 'theta' array and a '{target}' array")
    theta, values = np.asarray(theta, dtype=float), np.asarray(values, dtype=float)
    if len(values) != len(theta) or len(theta) == 0:
        raise ValueError(f"training data has {len(theta)} Θ rows and {len(values)} '{target}' rows")
    if not (np.all(np.isfinite(theta)) and np.all(np.isfinite(values))):
        raise ValueError("training data holds NaN or inf")
    return theta, values


def check_theta(theta: np.ndarray, width: int) -> np.ndarray:
    """One Θ as a float vector of the width the learner was fitted on."""
    arr = np.asarray(theta, dtype=float).reshape(-1)
    if arr.size != width:
        raise ValueError(f"this learner was fitted on Θ of {width} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("Θ holds NaN or inf")
    return arr


def save_artifact(path: Path, meta: ArtifactMeta, state: dict[str, Any]) -> None:
    """meta.json beside state.pkl in folder ``path``, each written atomically."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    tmp = path / "state.pkl.tmp"
    with open(tmp, "wb") as f:
        pickle.dump(state, f)
    tmp.replace(path / "state.pkl")
    tmp = path / "meta.json.tmp"
    tmp.write_text(json.dumps(asdict(meta), indent=2))
    tmp.replace(path / "meta.json")


def load_artifact(path: Path, learner: str, n_books: int | None = None) -> tuple[ArtifactMeta, dict]:
    """Read what :func:`save_artifact` wrote, refusing another learner, format or N."""
    path = Path(path)
    if not (path / "meta.json").exists():
        raise FileNotFoundError(f"no learner artifact in {path} (expected meta.json and state.pkl)")
    meta = ArtifactMeta(**json.loads((path / "meta.json").read_text()))
    if meta.learner != learner:
        raise ValueError(f"{path} holds a {meta.learner!r} learner, not {learner!r}")
    if meta.format != ARTIFACT_FORMAT:
        raise ValueError(f"{path} has artifact format {meta.format}; this version reads {ARTIFACT_FORMAT}")
    if n_books is not None and meta.n_books != n_books:
        raise ValueError(f"{path} was fitted for N = {meta.n_books} stored books, not N = {n_books}")
    with open(path / "state.pkl", "rb") as f:
        state = pickle.load(f)
    return meta, state


def smallest_k(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k smallest values, smallest first (ties in index order); a partial sort."""
    if k >= len(values):
        return np.argsort(values, kind="stable")
    part = np.argpartition(values, k - 1)[:k]
    return part[np.argsort(values[part], kind="stable")]
