"""Small hand-made scenes with known answers, shared by the solver tests."""

from __future__ import annotations

import numpy as np

from bookshelf_env.geometry import Book, Shelf
from bookshelf_env.instance import Instance

STORED_POSES = np.array([[-60.0, 40.0, 0.0], [-20.0, 30.0, 0.0], [20.0, 35.0, 0.0]])


def easy_instance(in_hand_x: float = 60.0) -> Instance:
    """Three upright books on the left, room for the 20 px in-hand book on the right."""
    return Instance(
        Shelf(),
        (Book(20, 80), Book(20, 60), Book(20, 70)),
        STORED_POSES,
        Book(20, 70),
        before_placement=np.vstack([STORED_POSES, [in_hand_x, 35.0, 0.05]]),
    )
