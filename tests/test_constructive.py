"""The constructive baseline on hand-made scenes: a tall book in hand lies down, or nothing fits."""

import numpy as np

from bookshelf_env import verify
from bookshelf_env.geometry import Book, Shelf
from bookshelf_env.instance import Instance
from policies import make_policy
from solvers.constructive import ConstructiveSolver, constructive_placement

LEFT_POSES = np.array([[-80.0, 40.0, 0.0], [-64.0, 30.0, 0.0], [-48.0, 35.0, 0.0]])


def _tall_in_hand(in_hand: Book) -> Instance:
    return Instance(Shelf(), (Book(15, 80), Book(15, 60), Book(15, 70)), LEFT_POSES, in_hand)


def test_a_book_taller_than_the_shelf_is_placed_lying_down_and_verified():
    inst = _tall_in_hand(Book(20, 120))  # 120 px tall in a 110 px shelf
    placement = constructive_placement(inst)
    assert abs(abs(placement[-1, 2]) - np.pi / 2) < 1e-9 and placement[-1, 1] == 10.0
    assert verify(inst, placement).success
    result = make_policy("mpcc_constructive").solve(inst)  # the MPCC from that start keeps it lying
    assert result.found and verify(inst, result.placement).success


def test_a_book_that_fits_neither_way_is_reported_infeasible_not_claimed():
    poses = np.array([[-60.0, 40.0, 0.0], [-20.0, 30.0, 0.0], [20.0, 35.0, 0.0]])
    inst = Instance(Shelf(), (Book(20, 80), Book(20, 60), Book(20, 70)), poses, Book(25, 130))
    result = ConstructiveSolver().solve(inst)  # lying, it needs 130 px of floor: there is no such room
    assert not result.found and result.placement is None
