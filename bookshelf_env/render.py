"""Headless pictures of a shelf: the instance, a placement, and what the verifier found wrong.

Stored books are blue, the book in hand orange, each with its index (0..N-1 stored, N in hand: the
numbering of ``Violation.books``). Every violation a ``Verdict`` names is marked in its colour
(:data:`VIOLATION_COLOURS`): books in an overlapping pair, outside the shelf or upside down are
outlined (upside down also crossed), a book above the floor gets a line down to the floor, and a
book the stability test moved, turned or lost from the floor gets its final pose drawn as an
outline (moved: the full outline; turned: an outline inset a little inside it, so a book that did
both shows both). Without a placement the book in hand is drawn above the shelf, "in the hand".
With ``key=True`` (the default, and so ``env.render()``'s images) a key under the shelf names the
colours used.

:class:`HumanWindow` shows frames in a pygame window (``render_mode="human"``; the ``human``
extra). Headless machines can use ``SDL_VIDEODRIVER=dummy``.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from bookshelf_env.geometry import vertices
from bookshelf_env.instance import Instance

_WALL = (70, 70, 70)
_BACKGROUND = (250, 250, 245)
_STORED = (120, 160, 220)
_IN_HAND = (240, 160, 60)
_OUTLINE = (30, 30, 30)

_TEXT = (20, 20, 20)
BOOK_COLOURS: dict[str, tuple[int, int, int]] = {"stored": _STORED, "in_hand": _IN_HAND}  # RGB

# colour (RGB) of each violation kind a Verdict names, each its own
VIOLATION_COLOURS: dict[str, tuple[int, int, int]] = {
    "overlap": (220, 30, 30),
    "outside_shelf": (0, 150, 150),
    "not_on_floor": (0, 140, 0),
    "upside_down": (130, 70, 0),
    "moved_by_physics": (200, 0, 200),
    "turned_by_physics": (215, 165, 0),
    "fell_off_floor": (110, 0, 230),
}
# what each mark means, for the key
VIOLATION_MARKS: dict[str, str] = {
    "overlap": "overlap (the pair outlined)",
    "outside_shelf": "outside the shelf (outlined)",
    "not_on_floor": "above the floor (line to it)",
    "upside_down": "upside down (crossed)",
    "moved_by_physics": "moved by physics (ring: where it ends)",
    "turned_by_physics": "turned by physics (inner ring: where it ends)",
    "fell_off_floor": "fell off the floor (ring: where it ends)",
}
_OUTLINED = ("outside_shelf", "upside_down", "overlap")  # drawn in this order: the last one shows
_FINAL_POSE = ("moved_by_physics", "turned_by_physics", "fell_off_floor")


def render_scene(
    instance: Instance,
    placement: np.ndarray | None = None,
    verdict=None,
    scale: float = 3.0,
    key: bool = True,
    indices: bool = True,
) -> np.ndarray:
    """An RGB image (uint8, H × W × 3) of ``instance``, or of ``placement`` with ``verdict`` marks.

    Args:
        instance: the problem.
        placement: (N+1, 3) poses to draw; None draws the stored books where they settled.
        verdict: a :class:`bookshelf_env.verify.Verdict` for ``placement``, to mark violations.
        scale: image pixels per px.
        key: add a key under the shelf naming the colours in the picture (figures with a legend of
            their own pass False).
        indices: write each book's index on it.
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
    violations = list(verdict.violations) if verdict is not None else []
    rings: dict[int, list[str]] = {}  # per book, the outlined kinds it breaks, in _OUTLINED order
    for kind in _OUTLINED:
        for v in violations:
            for i in v.books if v.kind == kind else ():
                if kind not in rings.setdefault(i, []):
                    rings[i].append(kind)
    thick, thin = max(1, int(scale * 1.2)), max(1, int(scale * 0.4))
    for i in range(n + 1):
        colour = _IN_HAND if i == n else _STORED
        draw.polygon(to_image(verts[i]), fill=colour, outline=_OUTLINE, width=thin)
        centre = verts[i].mean(axis=0)
        for k, kind in enumerate(rings.get(i, [])):  # a second or third kind: a ring inside the first
            ring = to_image(centre + (verts[i] - centre) * (1 - 0.18 * k))
            draw.line([*ring, ring[0]], fill=VIOLATION_COLOURS[kind], width=thick, joint="curve")
    for v in violations:
        i = v.books[0]
        if v.kind == "upside_down":  # a cross over the book
            ring = to_image(verts[i])
            draw.line([ring[0], ring[2]], fill=VIOLATION_COLOURS[v.kind], width=thick)
            draw.line([ring[1], ring[3]], fill=VIOLATION_COLOURS[v.kind], width=thick)
        elif v.kind == "not_on_floor":  # the gap from the lowest corner down to the floor
            low = verts[i][np.argmin(verts[i][:, 1])]
            gap = to_image(np.array([low, [low[0], 0.0]]))
            draw.line(gap, fill=VIOLATION_COLOURS[v.kind], width=thick)
    if verdict is not None and verdict.stability is not None:
        final = vertices(instance.sizes, verdict.stability.final_poses)
        for kind in _FINAL_POSE:
            for i in sorted({v.books[0] for v in violations if v.kind == kind}):
                ring = to_image(final[i])
                if kind == "turned_by_physics":  # inset, so it does not hide a moved ring on the same book
                    c = final[i].mean(axis=0)
                    ring = to_image(c + (final[i] - c) * 0.82)
                draw.line([*ring, ring[0]], fill=VIOLATION_COLOURS[kind], width=max(1, int(scale * 0.8)))
    if indices:
        font = _font(max(9, round(8 * scale)))
        for i in range(n + 1):
            x, y = to_image(verts[i].mean(axis=0)[None])[0]
            draw.text((x, y), str(i), fill=_TEXT, font=font, anchor="mm")
    if key:
        kinds = sorted({v.kind for v in violations}, key=list(VIOLATION_COLOURS).index)
        image = _with_key(image, kinds, scale, n)
    return np.asarray(image, dtype=np.uint8)


def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)  # Pillow >= 10.1 ships a scalable default font
    except TypeError:  # an older Pillow: its fixed bitmap font
        return ImageFont.load_default()


def _with_key(image: Image.Image, kinds: list[str], scale: float, n_books: int) -> Image.Image:
    """``image`` with a key below it: the books' colours and index, then each violation kind drawn."""
    font = _font(max(9, round(3.6 * scale)))
    entries = [
        (_STORED, f"stored book (index 0-{n_books - 1})"),
        (_IN_HAND, f"book in hand (index {n_books})"),
    ]
    entries += [(VIOLATION_COLOURS[k], VIOLATION_MARKS[k]) for k in kinds]
    line = round(5.5 * scale)
    width = image.width
    # two entries a line while they fit, else one
    per_line = 2 if max(font.getlength(t) for _, t in entries) + 2 * line < width / 2 - line else 1
    lines = -(-len(entries) // per_line)
    out = Image.new("RGB", (width, image.height + lines * line + line // 2), _BACKGROUND)
    out.paste(image, (0, 0))
    draw = ImageDraw.Draw(out)
    for k, (colour, text) in enumerate(entries):
        x = line // 2 + (k % per_line) * (width // per_line)
        y = image.height + (k // per_line) * line + line // 4
        box = (x, y + line // 6, x + line * 2 // 3, y + line * 5 // 6)
        if k < 2:
            draw.rectangle(box, fill=colour, outline=_OUTLINE)
        else:
            draw.rectangle(box, outline=colour, width=max(1, int(scale * 0.8)))
        draw.text((x + line, y + line // 2), text, fill=_TEXT, font=font, anchor="lm")
    return out


class HumanWindow:
    """A pygame window that shows RGB frames (``render_mode="human"``), opened on the first frame.

    Raises:
        ImportError: pygame is missing (``pip install 'bookplace[human]'``).
    """

    def __init__(self, title: str = "BookPlace-v0", fps: float = 2.0) -> None:
        self.title, self.fps = title, fps
        self._screen = None
        self._clock = None

    def show(self, frame: np.ndarray) -> None:
        """Draw ``frame`` (H × W × 3 uint8), resizing the window to it, and keep the window responsive."""
        try:
            import pygame
        except ImportError as e:
            raise ImportError(
                "render_mode='human' needs pygame: pip install 'bookplace[human]' (on a machine "
                "without a display, also set SDL_VIDEODRIVER=dummy)"
            ) from e
        height, width = frame.shape[:2]
        if self._screen is None:
            pygame.display.init()  # the display only: no audio device is opened
            pygame.display.set_caption(self.title)
            self._clock = pygame.time.Clock()
        if self._screen is None or self._screen.get_size() != (width, height):
            self._screen = pygame.display.set_mode((width, height))
        surface = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.fps)

    @property
    def is_open(self) -> bool:
        """Whether a window was opened and not closed yet."""
        return self._screen is not None

    def close(self) -> None:
        """Close the window (nothing happens if none was opened)."""
        if self._screen is None:
            return
        import pygame

        pygame.display.quit()
        self._screen = None
