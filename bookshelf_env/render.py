"""Headless pictures of a shelf: the instance, a placement, and what the verifier found wrong.

Stored books are blue, the book in hand orange. Books in an overlapping pair are outlined in red;
a book the stability test moved gets its final pose drawn as a magenta outline. Without a
placement the book in hand is drawn above the shelf, "in the hand".
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from bookshelf_env.geometry import vertices
from bookshelf_env.instance import Instance

_WALL = (70, 70, 70)
_BACKGROUND = (250, 250, 245)
_STORED = (120, 160, 220)
_IN_HAND = (240, 160, 60)
_OVERLAP = (220, 30, 30)
_MOVED = (200, 0, 200)
_OUTLINE = (30, 30, 30)


def render_scene(
    instance: Instance,
    placement: np.ndarray | None = None,
    verdict=None,
    scale: float = 3.0,
) -> np.ndarray:
    """An RGB image (uint8, H × W × 3) of ``instance``, or of ``placement`` with ``verdict`` marks.

    Args:
        instance: the problem.
        placement: (N+1, 3) poses to draw; None draws the stored books where they settled.
        verdict: a :class:`bookshelf_env.verify.Verdict` for ``placement``, to mark violations.
        scale: image pixels per px.
    """
    shelf = instance.shelf
    margin, wall = 10.0, 6.0
    top = max(b.height for b in (*instance.stored, instance.in_hand)) + margin
    width_px = shelf.width + 2 * (margin + wall)
    height_px = top + shelf.height + wall + margin
    image = Image.new("RGB", (int(width_px * scale), int(height_px * scale)), _BACKGROUND)
    draw = ImageDraw.Draw(image)

    def to_image(points: np.ndarray) -> list[tuple[float, float]]:
        xs = (points[:, 0] - shelf.left + margin + wall) * scale
        ys = (top + shelf.height - points[:, 1]) * scale
        return list(zip(xs.tolist(), ys.tolist(), strict=True))

    box = np.array(
        [
            [shelf.left - wall, -wall],
            [shelf.right + wall, -wall],
            [shelf.right + wall, shelf.height],
            [shelf.right, shelf.height],
            [shelf.right, 0],
            [shelf.left, 0],
            [shelf.left, shelf.height],
            [shelf.left - wall, shelf.height],
        ]
    )
    draw.polygon(to_image(box), fill=_WALL)

    n = instance.n_books
    if placement is None:
        hand = instance.in_hand
        lift = np.array(
            [[shelf.right - hand.width / 2 - 2, shelf.height + margin / 2 + hand.height / 2, 0.0]]
        )
        poses = np.vstack([instance.stored_poses, lift])
    else:
        poses = np.asarray(placement, dtype=float)
    verts = vertices(instance.sizes, poses)
    flagged: set[int] = set()
    if verdict is not None:
        for v in verdict.violations:
            if v.kind == "overlap":
                flagged.update(v.books)
    for i in range(n + 1):
        colour = _IN_HAND if i == n else _STORED
        line = _OVERLAP if i in flagged else _OUTLINE
        draw.polygon(
            to_image(verts[i]),
            fill=colour,
            outline=line,
            width=max(1, int(scale * (1.2 if i in flagged else 0.4))),
        )
    if verdict is not None and verdict.stability is not None:
        moved = {
            v.books[0] for v in verdict.violations if v.kind in ("moved_by_physics", "turned_by_physics")
        }
        if moved:
            final = vertices(instance.sizes, verdict.stability.final_poses)
            for i in sorted(moved):
                ring = to_image(final[i])
                draw.line([*ring, ring[0]], fill=_MOVED, width=max(1, int(scale * 0.8)))
    return np.asarray(image, dtype=np.uint8)


def save_png(image: np.ndarray, path: str) -> None:
    """Write an RGB array as a PNG file."""
    Image.fromarray(image).save(path)
