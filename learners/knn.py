"""K nearest neighbours in Θ: the neighbours' solutions as ranked warm starts.

Distance is Euclidean in scaled Θ. Θ mixes px (positions, sizes) and rad (angles), so by default
each entry is divided by its standard deviation over the training set ("standard"); the paper's
raw Euclidean distance, in which angles barely count, is ``scaling="raw"``. The library is kept
as a scipy cKDTree; queries go through it (``search="kdtree"``) or through one matrix-vector
product over the whole library (``search="brute"``). In 17 dimensions a k-d tree prunes little:
on 5205 rows brute force measured faster (BENCHMARKS.md), so ``"auto"`` (default) uses it up to
``BRUTE_MAX_ROWS`` rows. Candidates are the neighbours' continuous solutions (``target="x"``, for the
MPCC) or binary vectors (``target="binaries"``, for the pinned QP), nearest first, without
duplicates.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from bookshelf_env.geometry import n_books_from_theta
from learners.base import ArtifactMeta, check_theta, load_artifact, save_artifact, training_arrays

BRUTE_MAX_ROWS = 50_000  # "auto" search: brute force up to here (≈ 1 ms per query), then the tree


@dataclass(frozen=True)
class KNNConfig:
    """Settings of :class:`KNNProposer`."""

    target: str = "x"  # "x": continuous solutions; "binaries": binary vectors
    scaling: str = "standard"  # "standard": Θ / its training std; "raw": the paper's plain Θ
    search: str = "auto"  # "auto", "brute" (one mat-vec over the library) or "kdtree"

    def __post_init__(self) -> None:
        if self.target not in ("x", "binaries"):
            raise ValueError(f"KNNConfig.target must be 'x' or 'binaries', got {self.target!r}")
        if self.scaling not in ("standard", "raw"):
            raise ValueError(f"KNNConfig.scaling must be 'standard' or 'raw', got {self.scaling!r}")
        if self.search not in ("auto", "brute", "kdtree"):
            raise ValueError(f"KNNConfig.search must be 'auto', 'brute' or 'kdtree', got {self.search!r}")


class KNNProposer:
    """Nearest neighbours in Θ; ``propose`` returns up to k distinct neighbour solutions."""

    name = "knn"

    def __init__(self, config: KNNConfig | None = None) -> None:
        self.config = config or KNNConfig()
        self.scale_: np.ndarray | None = None
        self.tree_: cKDTree | None = None
        self.targets_: np.ndarray | None = None

    def fit(self, data: Any) -> KNNProposer:
        theta, targets = training_arrays(data, self.config.target)
        n_books_from_theta(theta.shape[1])
        if self.config.scaling == "standard":
            std = theta.std(axis=0)
            self.scale_ = np.where(std > 1e-9, std, 1.0)
        else:
            self.scale_ = np.ones(theta.shape[1])
        self._index(theta / self.scale_)
        self.targets_ = targets.astype(np.int8) if self.config.target == "binaries" else targets
        return self

    def _index(self, scaled: np.ndarray) -> None:
        self.tree_ = cKDTree(scaled)
        self._library = np.ascontiguousarray(scaled, dtype=np.float64)
        self._sqnorm = np.einsum("ij,ij->i", self._library, self._library)
        search = self.config.search
        self._brute = search == "brute" or (search == "auto" and len(scaled) <= BRUTE_MAX_ROWS)

    def _nearest(self, query: np.ndarray, ask: int) -> np.ndarray:
        """Indices of the ``ask`` nearest library rows, nearest first."""
        if not self._brute:
            return np.atleast_1d(self.tree_.query(query, k=ask)[1])
        d2 = self._sqnorm - 2.0 * (self._library @ query)  # |x − q|² − |q|²: the same order
        if ask < len(d2):
            part = np.argpartition(d2, ask - 1)[:ask]
            return part[np.argsort(d2[part], kind="stable")]
        return np.argsort(d2, kind="stable")

    def _check_fitted(self) -> None:
        if self.tree_ is None:
            raise RuntimeError("KNNProposer is not fitted: call fit(data) or KNNProposer.load(path)")

    def propose(self, theta: np.ndarray, k: int) -> list[np.ndarray]:
        """The k nearest training solutions, nearest first, duplicates dropped."""
        self._check_fitted()
        if not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be an int >= 1, got {k!r}")
        query = check_theta(theta, self.tree_.m) / self.scale_
        n = self.tree_.n
        ask = min(n, k)
        while True:
            idx = self._nearest(query, ask)
            out: list[np.ndarray] = []
            seen: set[bytes] = set()
            for i in idx:
                key = self.targets_[i].tobytes()
                if key not in seen:
                    seen.add(key)
                    out.append(self.targets_[i].copy())
                if len(out) == k:
                    return out
            if ask >= n:
                return out
            ask = min(n, ask * 4)

    @property
    def data_size(self) -> int:
        self._check_fitted()
        return self.tree_.n

    def save(self, path: Path) -> None:
        self._check_fitted()
        meta = ArtifactMeta(
            self.name,
            self.config.target,
            n_books_from_theta(self.tree_.m),
            self.tree_.n,
            settings=asdict(self.config),
        )
        save_artifact(
            path,
            meta,
            {"theta": self.tree_.data * self.scale_, "scale": self.scale_, "targets": self.targets_},
        )

    @classmethod
    def load(cls, path: Path, n_books: int | None = None) -> KNNProposer:
        meta, state = load_artifact(path, cls.name, n_books)
        proposer = cls(KNNConfig(**meta.settings))
        proposer.scale_ = state["scale"]
        proposer._index(state["theta"] / state["scale"])
        proposer.targets_ = state["targets"]
        return proposer
