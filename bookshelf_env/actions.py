"""How an action becomes a placement: the absolute scaling, and the displacement scale of the delta
and residual modes (see ``BookPlaceEnv``'s Action Space)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bookshelf_env.geometry import POSE_LIMIT_PX, Shelf
from bookshelf_env.plain_kwargs import from_plain

ACTION_MODES = ("absolute", "delta", "residual")


@dataclass(frozen=True)
class DeltaScale:
    """A displacement action's step per action unit: an action entry of ±1 moves a pose by this
    (``action_mode="delta"`` and ``"residual"``)."""

    x_px: float = 20.0
    y_px: float = 10.0
    theta_rad: float = 0.25

    def __post_init__(self) -> None:
        for name in ("x_px", "y_px", "theta_rad"):
            value = getattr(self, name)
            if (
                not isinstance(value, int | float | np.integer | np.floating)
                or isinstance(value, bool)
                or not np.isfinite(value)
                or value <= 0
            ):
                raise ValueError(f"DeltaScale.{name} must be a finite number > 0, got {value!r}")
        for name in ("x_px", "y_px"):  # so that base + one action unit stays within the pose limit
            if getattr(self, name) > POSE_LIMIT_PX / 2:
                raise ValueError(
                    f"DeltaScale.{name} must be at most {POSE_LIMIT_PX / 2:g} px (half the pose limit), "
                    f"got {getattr(self, name)!r}"
                )

    def as_array(self) -> np.ndarray:
        """(3,) px, px, rad per action unit."""
        return np.array([self.x_px, self.y_px, self.theta_rad], dtype=float)


# The residual mode's default: small enough that Gaussian exploration around the constructive
# placement stays verified (σ = 0.5 px in x already costs 1 % of instances, rl-interface.md), large
# enough to slide a book off a neighbour. The prototype's PPO reached 200/200 with it.
RESIDUAL_SCALE = DeltaScale(x_px=2.0, y_px=0.5, theta_rad=0.02)


def as_delta_scale(value: Any) -> DeltaScale:
    """A :class:`DeltaScale` from itself, a sequence ``(x_px, y_px, theta_rad)`` or a dict of those keys.

    Raises:
        ValueError: a sequence of another length, unknown keys, or a value that is not > 0.
        TypeError: anything else.
    """
    if isinstance(value, DeltaScale | Mapping):
        return from_plain(DeltaScale, value, "delta_scale")
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes):
        items = (
            np.asarray(value, dtype=object).ravel().tolist() if isinstance(value, np.ndarray) else list(value)
        )
        if len(items) != 3:
            raise ValueError(
                f"delta_scale needs 3 numbers (x_px, y_px, theta_rad), got {len(items)}: {value!r}"
            )
        return DeltaScale(*items)
    raise TypeError(
        "delta_scale must be a DeltaScale, a sequence (x_px, y_px, theta_rad) or a dict of those keys, "
        f"got {type(value).__name__}"
    )


def placement_to_action(placement: np.ndarray, shelf: Shelf) -> np.ndarray:
    """Flat float32 action in [-1, 1] for an (N+1, 3) placement (``action_mode="absolute"``).

    x ∈ [-W/2, W/2] maps to [-1, 1], y ∈ [0, H] to [-1, 1], θ ∈ [-π/2, π/2] to [-1, 1];
    values outside those ranges map outside [-1, 1] (the env clips them).
    """
    p = np.asarray(placement, dtype=float).reshape(-1, 3)
    scaled = np.column_stack(
        [p[:, 0] / (shelf.width / 2), p[:, 1] / (shelf.height / 2) - 1.0, p[:, 2] / (np.pi / 2)]
    )
    return scaled.ravel().astype(np.float32)


def action_to_placement(action: np.ndarray, shelf: Shelf, n_books: int) -> np.ndarray:
    """Inverse of :func:`placement_to_action`: an (N+1, 3) float64 placement."""
    a = np.asarray(action, dtype=float)
    if a.size != 3 * (n_books + 1):
        raise ValueError(
            f"an action for N = {n_books} stored books has {3 * (n_books + 1)} entries "
            f"((N+1) books × x, y, θ), got shape {a.shape}"
        )
    a = a.reshape(-1, 3)
    return np.column_stack(
        [a[:, 0] * (shelf.width / 2), (a[:, 1] + 1.0) * (shelf.height / 2), a[:, 2] * (np.pi / 2)]
    )
