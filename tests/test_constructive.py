"""A book in hand taller than the shelf, on hand-made scenes: the constructive baseline and the MPCC's
guesses lay it down (and verify accepts the result), or nothing fits and they say so."""

import numpy as np
import pytest

from bookplace import make_policy
from bookshelf_env import verify
from bookshelf_env.geometry import Book, Shelf
from bookshelf_env.instance import Instance
from solvers.constructive import ConstructiveSolver, constructive_placement
from solvers.guesses import guess_from_placement, initial_guess_vector, lay_down_tall_in_hand
from solvers.model import BookshelfModel
from solvers.mpcc import MPCCSolver

LEFT_POSES = np.array([[-80.0, 40.0, 0.0], [-64.0, 30.0, 0.0], [-48.0, 35.0, 0.0]])


# The before-scene of the tall-book instance: the book in hand lay on the floor right of the others.
TALL_BEFORE = np.vstack([LEFT_POSES, [25.0, 10.0, np.pi / 2]])


def _tall_in_hand(in_hand: Book, before: np.ndarray | None = None) -> Instance:
    return Instance(Shelf(), (Book(15, 80), Book(15, 60), Book(15, 70)), LEFT_POSES, in_hand, before)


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


def _lying(pose: np.ndarray) -> bool:
    return abs(abs(float(pose[2])) - np.pi / 2) < 0.05


def test_the_tall_books_before_scene_is_settled():
    inst = _tall_in_hand(Book(20, 120), TALL_BEFORE)
    assert verify(inst, inst.before_placement).success


@pytest.mark.parametrize("guess", ["manual", "theta"])
def test_mpcc_lays_a_book_taller_than_the_shelf_down_and_verify_accepts_it(guess):
    # Before: every guess stood the book in hand upright (mode UP), and IPOPT reported the NLP
    # infeasible from each.
    inst = _tall_in_hand(Book(20, 120), TALL_BEFORE)
    result = MPCCSolver().solve(inst, guess)
    assert result.found, result.status
    assert _lying(result.placement[-1])
    assert verify(inst, result.placement).success


@pytest.mark.parametrize("guess", ["manual", "theta"])
def test_named_guesses_start_a_tall_book_lying_in_mode_lr(guess):
    inst = _tall_in_hand(Book(20, 120), TALL_BEFORE)
    model = BookshelfModel.for_instance(inst)
    x0 = initial_guess_vector(model, inst, guess)
    lay = model.layout
    assert x0[lay.z(lay.in_hand, "LR")] == 1.0 and x0[lay.z(lay.in_hand, "UP")] == 0.0
    pose = model.placement(x0)[-1]
    assert _lying(pose) and pose[1] == 10.0  # on the floor: half its 20 px width
    assert inst.shelf.left + 60 <= pose[0] <= inst.shelf.right - 60  # its 120 px inside the shelf


def test_a_placement_guess_standing_a_tall_book_is_laid_down_inside_the_shelf():
    inst = _tall_in_hand(Book(20, 120))
    standing = np.vstack([LEFT_POSES, [80.0, 60.0, 0.0]])
    laid = lay_down_tall_in_hand(inst, standing)
    assert np.array_equal(laid[:-1], LEFT_POSES)
    assert np.allclose(laid[-1], [28.0, 10.0, -np.pi / 2])  # x moved in to 88 - 60
    model = BookshelfModel.for_instance(inst)
    assert np.array_equal(
        initial_guess_vector(model, inst, standing), guess_from_placement(model, inst.sizes, laid)
    )


def test_guesses_for_books_that_fit_upright_are_unchanged(instances):
    model = BookshelfModel.for_instance(instances[0])
    for inst in instances[:20]:
        upright = np.vstack([inst.stored_poses, [0.0, inst.in_hand.height / 2, 0.0]])
        assert np.array_equal(
            initial_guess_vector(model, inst, "theta"),
            guess_from_placement(model, inst.sizes, upright, in_hand="UP"),
        )
        assert np.array_equal(
            initial_guess_vector(model, inst, "manual"),
            guess_from_placement(model, inst.sizes, inst.before_placement, in_hand="UP"),
        )


def test_mpcc_reports_a_book_that_cannot_fit_infeasible():
    # 3 × 20 px stored books and a 120 px book lying need 180 px of floor; the shelf has 176.
    poses = np.array([[-60.0, 40.0, 0.0], [-10.0, 30.0, 0.0], [40.0, 35.0, 0.0]])
    inst = Instance(Shelf(), (Book(20, 80), Book(20, 60), Book(20, 70)), poses, Book(20, 120))
    assert constructive_placement(inst) is None
    result = MPCCSolver().solve(inst, "theta")
    assert not result.found
