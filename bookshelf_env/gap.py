"""Placements built by rule, with no optimisation: the widest free gap, all upright side by side,
and the constructive placement made of the two.

These are geometry, not solvers: the env's delta action mode (its zero action) and residual action
mode (its default base placement) use them, and the constructive baseline
(``solvers.constructive``) wraps :func:`constructive_placement` behind the solver interface.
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


def upright_placement(instance: Instance) -> np.ndarray | None:
    """Every book upright side by side (the book in hand lying if it is taller than the shelf), evenly
    spaced, the book in hand inserted where it moves the stored books least; None if they do not fit."""
    n = instance.n_books
    footprint = in_hand_footprint(instance)
    if footprint is None:
        return None
    widths, heights = instance.sizes[:, 0].copy(), instance.sizes[:, 1].copy()
    widths[n], heights[n] = footprint[0], 2 * footprint[1]
    spare = instance.shelf.width - widths.sum()
    if spare < 0 or heights.max() > instance.shelf.height:
        return None
    gap = spare / (n + 2)
    order_stored = np.argsort(instance.stored_poses[:, 0], kind="stable")
    best, best_cost = None, np.inf
    for slot in range(n + 1):
        order = [*order_stored[:slot], n, *order_stored[slot:]]
        placement = np.zeros((n + 1, 3))
        x = instance.shelf.left + gap
        for book in order:
            placement[book] = (x + widths[book] / 2, heights[book] / 2, footprint[2] if book == n else 0.0)
            x += widths[book] + gap
        cost = float(np.sum((placement[:n, :2] - instance.stored_poses[:, :2]) ** 2))
        if cost < best_cost:
            best, best_cost = placement, cost
    return best


def constructive_placement(instance: Instance) -> np.ndarray | None:
    """The gap placement when one exists, else all upright side by side; None only when neither fits
    (the books are wider than the shelf, or the book in hand fits it neither way). Every generated
    instance has one: N + 1 books of at most 40 px fit the shelf of N side by side."""
    placement = gap_placement(instance)
    return placement if placement is not None else upright_placement(instance)
