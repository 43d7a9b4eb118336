"""A book placement instance: the shelf, the stored books where they settled, the book in hand."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from bookshelf_env.geometry import POSE_LIMIT_PX, Book, Shelf, pack_theta, unpack_theta, wrap_angle


def _frozen_array(values: Any, shape_tail: int, name: str) -> np.ndarray:
    if np.ma.is_masked(values):
        raise ValueError(f"{name} must be plain numbers; this masked array has masked entries")
    try:
        arr = np.array(values, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"{name} must be an (n, {shape_tail}) array of numbers: {e}") from e
    if arr.ndim != 2 or arr.shape[1] != shape_tail:
        raise ValueError(f"{name} must have shape (n, {shape_tail}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    far = np.argwhere(np.abs(arr[:, :2]) > POSE_LIMIT_PX)
    if far.size:
        row, col = far[0]
        raise ValueError(
            f"{name}[{row}] {'xy'[col]} must be within ±{POSE_LIMIT_PX:g} px, got {arr[row, col]!r}"
        )
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Instance:
    """One problem: insert ``in_hand`` into ``shelf`` holding ``stored`` books at ``stored_poses``.

    Attributes:
        shelf: the shelf interior.
        stored: the N stored books, indexed left to right.
        stored_poses: (N, 3) settled poses (x, y, θ) of the stored books, θ in [-π/2, π/2).
        in_hand: the book to insert.
        before_placement: (N+1, 3) poses of the settled scene before the in-hand book was taken
            out (stored books in index order, then the in-hand book), or None for an instance
            known only by Θ. It is a placement a generator knows to be physically settled:
            privileged information that the observation does not carry.
    """

    shelf: Shelf
    stored: tuple[Book, ...]
    stored_poses: np.ndarray
    in_hand: Book
    before_placement: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.shelf, Shelf):
            raise ValueError(f"Instance.shelf must be a Shelf, got {self.shelf!r}")
        if isinstance(self.stored, str | bytes) or not hasattr(self.stored, "__iter__"):
            raise ValueError(f"Instance.stored must be a sequence of Book, got {self.stored!r}")
        object.__setattr__(self, "stored", tuple(self.stored))
        if len(self.stored) < 1:
            raise ValueError("an Instance needs at least one stored book")
        for i, book in enumerate((*self.stored, self.in_hand)):
            if not isinstance(book, Book):
                where = "Instance.in_hand" if i == len(self.stored) else f"Instance.stored[{i}]"
                raise ValueError(f"{where} must be a Book, got {book!r}")
        poses = _frozen_array(self.stored_poses, 3, "stored_poses")
        if len(poses) != len(self.stored):
            raise ValueError(f"stored_poses has {len(poses)} rows for {len(self.stored)} stored books")
        object.__setattr__(self, "stored_poses", poses)
        if self.before_placement is not None:
            before = _frozen_array(self.before_placement, 3, "before_placement")
            if len(before) != self.n_books + 1:
                raise ValueError(f"before_placement needs N+1 = {self.n_books + 1} rows, got {len(before)}")
            object.__setattr__(self, "before_placement", before)

    @property
    def n_books(self) -> int:
        """N, the number of stored books."""
        return len(self.stored)

    # sizes and Θ are read on every candidate a solver tries: built once (the instance is frozen)
    # and read-only, like stored_poses
    @cached_property
    def sizes(self) -> np.ndarray:
        """(N+1, 2) widths and heights: stored books in index order, then the in-hand book."""
        sizes = np.array([(b.width, b.height) for b in (*self.stored, self.in_hand)])
        sizes.setflags(write=False)
        return sizes

    @cached_property
    def theta(self) -> np.ndarray:
        """Θ ∈ R^(5N+2), float64 (geometry.py gives the layout)."""
        theta = pack_theta(self.sizes[:-1], self.stored_poses, self.sizes[-1])
        theta.setflags(write=False)
        return theta

    @classmethod
    def from_theta(cls, theta: np.ndarray, shelf: Shelf | None = None) -> Instance:
        """An instance known only by its observation Θ (no before-scene).

        Raises:
            ValueError: Θ is not 5N + 2 long, or a size or pose is outside the ranges of
                :mod:`bookshelf_env.geometry` (``BOOK_SIZE_RANGE_PX``, ``POSE_LIMIT_PX``).
        """
        sizes, poses, in_hand = unpack_theta(theta)
        with np.errstate(invalid="ignore"):  # an infinite θ becomes NaN, refused as not finite
            poses[:, 2] = wrap_angle(poses[:, 2])
        return cls(
            shelf=shelf or Shelf(),
            stored=tuple(Book(float(w), float(h)) for w, h in sizes),
            stored_poses=poses,
            in_hand=Book(float(in_hand[0]), float(in_hand[1])),
        )

    def to_dict(self) -> dict[str, Any]:
        """A JSON-safe dict: shelf, stored (size and pose), in_hand, before_placement."""
        return {
            "shelf": {"width": self.shelf.width, "height": self.shelf.height},
            "stored": [
                {"width": b.width, "height": b.height, "x": x, "y": y, "theta": t}
                for b, (x, y, t) in zip(self.stored, self.stored_poses.tolist(), strict=True)
            ],
            "in_hand": {"width": self.in_hand.width, "height": self.in_hand.height},
            "before_placement": None if self.before_placement is None else self.before_placement.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Instance:
        """Inverse of :meth:`to_dict`; raises ValueError naming a missing or malformed field."""
        try:
            shelf = Shelf(float(data["shelf"]["width"]), float(data["shelf"]["height"]))
            stored = tuple(Book(float(s["width"]), float(s["height"])) for s in data["stored"])
            poses = [(float(s["x"]), float(s["y"]), float(s["theta"])) for s in data["stored"]]
            in_hand = Book(float(data["in_hand"]["width"]), float(data["in_hand"]["height"]))
        except (KeyError, IndexError, TypeError, ValueError, OverflowError) as e:
            raise ValueError(
                "an instance dict needs shelf {width, height}, stored [{width, height, x, y, "
                "theta}], in_hand {width, height} and optionally before_placement; "
                f"problem: {e!r}"
            ) from e
        return cls(shelf, stored, np.array(poses), in_hand, data.get("before_placement"))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Instance):
            return NotImplemented
        same_before = (self.before_placement is None and other.before_placement is None) or (
            self.before_placement is not None
            and other.before_placement is not None
            and np.array_equal(self.before_placement, other.before_placement)
        )
        return (
            self.shelf == other.shelf
            and self.stored == other.stored
            and self.in_hand == other.in_hand
            and np.array_equal(self.stored_poses, other.stored_poses)
            and same_before
        )

    __hash__ = None  # type: ignore[assignment]
