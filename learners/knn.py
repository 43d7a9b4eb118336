"""K nearest neighbours in Θ: the neighbours' solutions as ranked warm starts.

Distance is Euclidean in scaled Θ. Θ mixes px (positions, sizes) and rad (angles), so by default
each entry is divided by its standard deviation over the training set ("standard"); the paper's
raw Euclidean distance, in which angles barely count, is ``scaling="raw"``. The library is kept
as an array; queries go through one matrix-vector product over all of it (``search="brute"``) or
through a scipy cKDTree built on first use (``search="kdtree"``). In 17 dimensions a k-d tree prunes little:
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
from learners.base import (
    ArtifactError,
    ArtifactMeta,
    _column,
    check_theta,
    checked,
    config_from,
    load_artifact,
    save_artifact,
    smallest_k,
    training_arrays,
)

BRUTE_MAX_ROWS = 50_000  # "auto" search: brute force up to here (≈ 1 ms per query), then the tree


@dataclass(frozen=True)
class KNNConfig:
    """Settings of :class:`KNNProposer`."""

    target: str = "x"  # "x": continuous solutions; "binaries": binary vectors
    scaling: str = "standard"  # "standard": Θ / its training std; "raw": the paper's plain Θ
    search: str = "auto"  # "auto", "brute" (one mat-vec over the library) or "kdtree"
    # target "x" only: also store each row's MPCC multipliers (data columns lam_x, lam_g) and propose
    # {"x", "lam_x", "lam_g"} mappings, primal-dual starts for solvers.mpcc.MPCCSolver
    duals: bool = False

    def __post_init__(self) -> None:
        if self.target not in ("x", "binaries"):
            raise ValueError(f"KNNConfig.target must be 'x' or 'binaries', got {self.target!r}")
        if self.scaling not in ("standard", "raw"):
            raise ValueError(f"KNNConfig.scaling must be 'standard' or 'raw', got {self.scaling!r}")
        if self.search not in ("auto", "brute", "kdtree"):
            raise ValueError(f"KNNConfig.search must be 'auto', 'brute' or 'kdtree', got {self.search!r}")
        if self.duals and self.target != "x":
            raise ValueError("KNNConfig.duals needs target='x' (multipliers belong to the MPCC's x)")


class KNNProposer:
    """Nearest neighbours in Θ; ``propose`` returns up to k distinct neighbour solutions."""

    name = "knn"

    def __init__(self, config: KNNConfig | None = None) -> None:
        self.config = config or KNNConfig()
        self.scale_: np.ndarray | None = None
        self.library_: np.ndarray | None = None  # training Θ / scale_, one row per instance
        self.targets_: np.ndarray | None = None
        self._tree: cKDTree | None = None
        self.widths_: tuple[int, ...] = ()  # duals: the widths of x, lam_x, lam_g in a target row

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
        self.widths_ = (targets.shape[1],)
        if self.config.duals:
            lams = [_column(data, name) for name in ("lam_x", "lam_g")]
            if any(lam is None for lam in lams):
                raise ValueError(
                    "KNNConfig(duals=True) needs training data with lam_x and lam_g columns (a dataset "
                    "of format version 2: regenerate it with `python train.py generate`)"
                )
            lams = [np.asarray(lam, dtype=float).reshape(len(targets), -1) for lam in lams]
            if not all(np.all(np.isfinite(lam)) for lam in lams):
                raise ValueError("training data holds rows without multipliers (NaN lam_x / lam_g)")
            self.widths_ = (targets.shape[1], lams[0].shape[1], lams[1].shape[1])
            self.targets_ = np.hstack([targets, *lams])
        return self

    def _candidate(self, row: np.ndarray) -> Any:
        if not self.config.duals:
            return row.copy()
        a, b = self.widths_[0], self.widths_[0] + self.widths_[1]
        return {"x": row[:a].copy(), "lam_x": row[a:b].copy(), "lam_g": row[b:].copy()}

    def _index(self, scaled: np.ndarray) -> None:
        self.library_ = np.ascontiguousarray(scaled, dtype=np.float64)
        self._sqnorm = np.einsum("ij,ij->i", self.library_, self.library_)
        self._tree = None
        search = self.config.search
        if search == "auto":
            search = "brute" if len(scaled) <= BRUTE_MAX_ROWS else "kdtree"
        self.search_ = search  # the search the queries use

    @property
    def tree_(self) -> cKDTree:
        """The library as a k-d tree, built on first use (brute-force search never needs it)."""
        self._check_fitted()
        if self._tree is None:
            self._tree = cKDTree(self.library_)
        return self._tree

    def _nearest(self, query: np.ndarray, ask: int) -> np.ndarray:
        """Indices of the ``ask`` nearest library rows, nearest first."""
        if self.search_ == "kdtree":
            return np.atleast_1d(self.tree_.query(query, k=ask)[1])
        return smallest_k(self._sqnorm - 2.0 * (self.library_ @ query), ask)  # |x − q|² − |q|²

    def _check_fitted(self) -> None:
        if self.library_ is None:
            raise RuntimeError("KNNProposer is not fitted: call fit(data) or KNNProposer.load(path)")

    def propose(self, theta: np.ndarray, k: int) -> list[Any]:
        """The k nearest training solutions, nearest first, duplicates dropped (with ``duals``:
        mappings with ``x``, ``lam_x``, ``lam_g``)."""
        self._check_fitted()
        if not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be an int >= 1, got {k!r}")
        n, width = self.library_.shape
        query = check_theta(theta, width) / self.scale_
        ask = min(n, k)
        while True:
            idx = self._nearest(query, ask)
            out: list[np.ndarray] = []
            seen: set[bytes] = set()
            for i in idx:
                key = self.targets_[i].tobytes()
                if key not in seen:
                    seen.add(key)
                    out.append(self._candidate(self.targets_[i]))
                if len(out) == k:
                    return out
            if ask >= n:
                return out
            ask = min(n, ask * 4)

    @property
    def data_size(self) -> int:
        self._check_fitted()
        return len(self.library_)

    def save(self, path: Path) -> None:
        """The library, its scale and targets as arrays in folder ``path`` (:func:`save_artifact`)."""
        self._check_fitted()
        meta = ArtifactMeta(
            self.name,
            self.config.target,
            n_books_from_theta(self.library_.shape[1]),
            len(self.library_),
            settings=asdict(self.config),
        )
        save_artifact(
            path,
            meta,
            {
                "theta": self.library_ * self.scale_,
                "scale": self.scale_,
                "targets": self.targets_,
                "widths": np.asarray(self.widths_, dtype=np.int64),
            },
        )

    @classmethod
    def load(cls, path: Path, n_books: int | None = None) -> KNNProposer:
        """A proposer saved by :meth:`save`; refuses another learner, N or an old or damaged artifact."""
        meta, arrays = load_artifact(path, cls.name, n_books)
        proposer = cls(config_from(KNNConfig, meta.settings, path))
        width = 5 * meta.n_books + 2
        theta = checked(arrays, "theta", (None, width))
        scale = checked(arrays, "scale", (width,))
        if np.any(scale <= 0):
            raise ArtifactError(f"{arrays.file}: the Θ scale must be positive, got {scale.tolist()}")
        targets = checked(arrays, "targets", (len(theta), None), finite=False)  # a label may lack duals
        if proposer.config.target == "binaries" and not np.isin(targets, (0, 1)).all():
            raise ArtifactError(f"{arrays.file}: a binaries learner's targets must be 0 or 1")
        widths = arrays["widths"] if "widths" in arrays else (targets.shape[1],)
        proposer.widths_ = tuple(int(w) for w in np.atleast_1d(widths))
        if proposer.config.target == "x" and not np.all(np.isfinite(targets[:, : proposer.widths_[0]])):
            raise ArtifactError(f"{arrays.file}: a learner of x holds NaN or inf solutions")
        proposer.scale_ = scale
        proposer._index(theta / scale)
        proposer.targets_ = targets
        return proposer
