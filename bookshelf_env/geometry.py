"""Exact 2-D geometry of books on a shelf, in the optimisation frame.

Frame (formulation.md §1): origin on the shelf floor, horizontally centred; x right, y up,
θ counter-clockwise, θ = 0 upright. Lengths in px (1 px = 1 mm), angles in rad.

A pose is a row ``(x, y, θ)``: the rectangle's centre and its rotation. A book's vertices follow
the paper's 1-based labels: v1 top-right, v2 bottom-right, v3 bottom-left, v4 top-left (when
upright). Θ, the observation, packs N stored books and the in-hand book into 5N + 2 numbers::

    Θ[5i : 5i+5] = x_i, y_i, θ_i, H_i, W_i      (stored book i, left to right)
    Θ[5N], Θ[5N+1] = H_h, W_h                    (book in hand; height before width)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Body-frame vertex offsets as multiples of (W/2, H/2): v1, v2, v3, v4.
_CORNER_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, -1.0], [-1.0, 1.0]])

THETA_STRIDE = 5  # entries of Θ per stored book

# The sizes the physics stays valid for (checked by Book, Shelf and Instance, so by from_dict,
# from_theta and verify too). A book's collision shape is its rectangle with corners rounded inwards
# by PhysicsConfig.corner_radius (< 5 px): at 2 × that radius pymunk's moment of inertia is zero and
# it aborts the interpreter, so books are at least 10 px, as the generator draws them. The upper
# bounds keep pymunk's numbers finite and meaningful (verify does not simulate beyond 1e4 px).
BOOK_SIZE_RANGE_PX = (10.0, 1000.0)  # a book's width and height
SHELF_SIZE_RANGE_PX = (10.0, 10_000.0)  # the shelf's width and height
POSE_LIMIT_PX = 10_000.0  # |x| and |y| of a stored pose or a before-scene pose


def check_length(where: str, value: float, bounds: tuple[float, float]) -> None:
    """Raise a ValueError naming ``where`` unless ``value`` is a finite length within ``bounds``."""
    lo, hi = bounds
    if not np.isfinite(value) or not lo <= value <= hi:
        raise ValueError(f"{where} must be a finite length in [{lo:g}, {hi:g}] px, got {value!r}")


@dataclass(frozen=True)
class Shelf:
    """The shelf interior: x ∈ [-width/2, width/2], y ∈ [0, height], no roof in the physics."""

    width: float = 176.0  # px, (max book width + 4) · 4
    height: float = 110.0  # px, max book height + 20

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            check_length(f"Shelf.{name}", getattr(self, name), SHELF_SIZE_RANGE_PX)

    @property
    def left(self) -> float:
        return -self.width / 2

    @property
    def right(self) -> float:
        return self.width / 2


@dataclass(frozen=True)
class Book:
    """A book's size: an axis-aligned W × H rectangle in its own frame."""

    width: float  # px
    height: float  # px

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            check_length(f"Book.{name}", getattr(self, name), BOOK_SIZE_RANGE_PX)


def wrap_angle(theta: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles into [-π/2, π/2): a rectangle looks the same after a half turn."""
    wrapped = (np.asarray(theta, dtype=float) + np.pi / 2) % np.pi - np.pi / 2
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def vertices(sizes: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Vertices v1..v4 of every book.

    Args:
        sizes: (B, 2) widths and heights.
        poses: (B, 3) rows x, y, θ.

    Returns:
        (B, 4, 2) vertex coordinates.
    """
    sizes = np.asarray(sizes, dtype=float).reshape(-1, 2)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    half = sizes / 2
    offsets = _CORNER_SIGNS[None, :, :] * half[:, None, :]  # (B, 4, 2) body frame
    rot = np.empty((len(poses), 2, 2))  # rows (c, -s), (s, c), filled without np.stack's overhead
    rot[:, 0, 0] = rot[:, 1, 1] = np.cos(poses[:, 2])
    rot[:, 1, 0] = np.sin(poses[:, 2])
    np.negative(rot[:, 1, 0], out=rot[:, 0, 1])
    return poses[:, None, :2] + np.einsum("bij,bkj->bki", rot, offsets)


def penetration_depth(verts_a: np.ndarray, verts_b: np.ndarray) -> float:
    """Penetration depth of two convex polygons by the separating-axis theorem.

    The smallest overlap of the two projections over every edge normal of both polygons: for
    rectangles that is the exact minimum translation distance. Positive means the interiors
    overlap by that much; zero or negative means they are separated (by at least that gap).
    """
    depth = np.inf
    for poly in (verts_a, verts_b):
        edges = np.roll(poly, -1, axis=0) - poly
        normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        pa, pb = verts_a @ normals.T, verts_b @ normals.T  # (4, axes)
        overlap = np.minimum(pa.max(0), pb.max(0)) - np.maximum(pa.min(0), pb.min(0))
        depth = min(depth, float(overlap.min()))
    return depth


def outside_distance(verts: np.ndarray, shelf: Shelf) -> float:
    """How far the furthest vertex lies outside the shelf interior (≤ 0 when inside)."""
    x, y = verts[..., 0], verts[..., 1]
    beyond = np.stack([shelf.left - x, x - shelf.right, -y, y - shelf.height])
    return float(beyond.max())


def floor_gap(verts: np.ndarray) -> float:
    """Height of a book's lowest vertex above the floor (negative when below it)."""
    return float(verts[..., 1].min())


def pack_theta(stored_sizes: np.ndarray, stored_poses: np.ndarray, in_hand: np.ndarray) -> np.ndarray:
    """Θ from stored sizes (N, 2: W, H), stored poses (N, 3) and the in-hand size (W, H)."""
    stored_sizes = np.asarray(stored_sizes, dtype=float).reshape(-1, 2)
    stored_poses = np.asarray(stored_poses, dtype=float).reshape(-1, 3)
    in_hand = np.asarray(in_hand, dtype=float).reshape(2)
    if len(stored_sizes) != len(stored_poses):
        raise ValueError(
            f"pack_theta needs one pose per stored book: got {len(stored_sizes)} sizes and "
            f"{len(stored_poses)} poses"
        )
    blocks = np.column_stack([stored_poses, stored_sizes[:, 1], stored_sizes[:, 0]])
    return np.concatenate([blocks.ravel(), in_hand[::-1]])


def unpack_theta(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_theta`: (stored sizes (N, 2: W, H), stored poses (N, 3), in-hand (W, H))."""
    try:
        theta = np.asarray(theta, dtype=float)
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"Θ must be a 1-D vector of 5N + 2 numbers: {e}") from e
    if theta.ndim != 1 or theta.size < THETA_STRIDE + 2 or (theta.size - 2) % THETA_STRIDE:
        raise ValueError(f"Θ must be a 1-D vector of 5N + 2 entries (17 for N = 3), got shape {theta.shape}")
    blocks = theta[:-2].reshape(-1, THETA_STRIDE)
    poses = blocks[:, :3].copy()
    sizes = blocks[:, [4, 3]].copy()
    return sizes, poses, theta[-2:][::-1].copy()


def n_books_from_theta(theta_size: int) -> int:
    """N, the number of stored books, for a Θ of the given length."""
    if theta_size < THETA_STRIDE + 2 or (theta_size - 2) % THETA_STRIDE:
        raise ValueError(f"a Θ of length {theta_size} is not 5N + 2 for any N ≥ 1")
    return (theta_size - 2) // THETA_STRIDE
