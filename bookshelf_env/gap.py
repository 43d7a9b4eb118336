"""The widest free gap of a shelf: where the book in hand fits with every stored book left alone.

Used by the env's delta action mode (its zero action) and by the constructive baseline
(``solvers.constructive``, which re-exports these names).
"""

from __future__ import annotations

import numpy as np

from bookshelf_env.geometry import vertices
from bookshelf_env.instance import Instance

GAP_CLEARANCE_PX = 1.0  # free space kept on each side of a book put in a gap


def in_hand_footprint(instance: Instance) -> tuple[float, float, float] | None:
    """(floor width, centre height, θ) of the book in hand: upright when it fits under the shelf's
    top, else lying on its side (θ = π/2); None when it fits neither way."""
    w, h = instance.sizes[-1]
    if h <= instance.shelf.height:
        return float(w), float(h) / 2, 0.0
    if w <= instance.shelf.height:
        return float(h), float(w) / 2, float(np.pi / 2)
    return None


def gap_placement(instance: Instance, clearance: float = GAP_CLEARANCE_PX) -> np.ndarray | None:
    """Stored books unmoved, the book in hand upright (lying, if it is taller than the shelf) in the
    widest fitting gap; None if none fits."""
    footprint = in_hand_footprint(instance)
    if footprint is None:
        return None
    width, y, angle = footprint
    sizes = instance.sizes
    verts = vertices(sizes[:-1], instance.stored_poses)
    spans = sorted((float(v[:, 0].min()), float(v[:, 0].max())) for v in verts)
    # Free intervals: from each right edge (or the left wall) to the next left edge (or the wall).
    best: tuple[float, float] | None = None
    reach = instance.shelf.left
    for lo, hi in [*spans, (instance.shelf.right, instance.shelf.right)]:
        if lo - reach >= width + 2 * clearance and (best is None or lo - reach > best[1] - best[0]):
            best = (reach, lo)
        reach = max(reach, hi)
    if best is None:
        return None
    x = (best[0] + best[1]) / 2
    return np.vstack([instance.stored_poses, [x, y, angle]])


def default_placement(instance: Instance) -> np.ndarray:
    """The delta action mode's zero action: :func:`gap_placement` when a gap fits the book in hand,
    else the stored books unmoved and the book in hand on the floor at the shelf's centre (x = 0),
    upright, or lying if it is taller than the shelf (upright, centre at half its height, if it fits
    neither way)."""
    placement = gap_placement(instance)
    if placement is not None:
        return placement
    footprint = in_hand_footprint(instance)
    if footprint is None:
        footprint = (0.0, float(instance.sizes[-1, 1]) / 2, 0.0)
    _, y, angle = footprint
    return np.vstack([instance.stored_poses, [0.0, y, angle]])
