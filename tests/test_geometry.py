import numpy as np
import pytest

from bookshelf_env.geometry import (
    Book,
    Shelf,
    floor_gap,
    n_books_from_theta,
    outside_distance,
    pack_theta,
    penetration_depth,
    unpack_theta,
    vertices,
    wrap_angle,
)


def test_vertices_follow_the_papers_labels():
    v = vertices([[20, 60]], [[0.0, 30.0, 0.0]])[0]
    np.testing.assert_allclose(v, [[10, 60], [10, 0], [-10, 0], [-10, 60]])


def test_a_book_lying_on_its_left_has_its_top_to_the_left():
    v = vertices([[20, 60]], [[0.0, 10.0, np.pi / 2]])[0]
    assert v[0, 0] < v[2, 0]  # v1 (top-right when upright) is now on the left
    assert floor_gap(v) == pytest.approx(0.0, abs=1e-9)


def test_penetration_depth_of_axis_aligned_boxes_is_the_overlap():
    a = vertices([[20, 60]], [[0.0, 30.0, 0.0]])[0]
    b = vertices([[20, 60]], [[17.0, 30.0, 0.0]])[0]
    assert penetration_depth(a, b) == pytest.approx(3.0)
    c = vertices([[20, 60]], [[25.0, 30.0, 0.0]])[0]
    assert penetration_depth(a, c) == pytest.approx(-5.0)


def test_penetration_depth_sees_a_tilted_corner_poking_in():
    a = vertices([[20, 60]], [[0.0, 30.0, 0.0]])[0]
    tilted = vertices([[20, 60]], [[31.0, 30.0, np.pi / 4]])[0]
    depth = penetration_depth(a, tilted)
    # The tilted book's leftmost corner reaches x = 31 - 10√2·cos(0°)… compute from its vertices.
    assert depth == pytest.approx(10.0 - tilted[:, 0].min(), abs=1e-9)
    assert penetration_depth(tilted, a) == pytest.approx(depth)


def test_outside_distance_and_floor_gap():
    shelf = Shelf()
    inside = vertices([[20, 60]], [[0.0, 30.0, 0.0]])[0]
    assert outside_distance(inside, shelf) <= 0
    beyond = vertices([[20, 60]], [[85.0, 30.0, 0.0]])[0]
    assert outside_distance(beyond, shelf) == pytest.approx(7.0)
    floating = vertices([[20, 60]], [[0.0, 35.0, 0.0]])[0]
    assert floor_gap(floating) == pytest.approx(5.0)


def test_theta_round_trip_puts_height_before_width():
    sizes = np.array([[15.0, 83.0], [20.0, 82.0], [37.0, 74.0]])
    poses = np.array([[-37.07, 7.42, 1.5713], [22.96, 40.92, 0.0017], [62.52, 36.94, -0.002]])
    theta = pack_theta(sizes, poses, [29.0, 56.0])
    expected = [
        -37.07,
        7.42,
        1.5713,
        83,
        15,
        22.96,
        40.92,
        0.0017,
        82,
        20,
        62.52,
        36.94,
        -0.002,
        74,
        37,
        56,
        29,
    ]
    np.testing.assert_allclose(theta, expected)
    s, p, h = unpack_theta(theta)
    np.testing.assert_allclose(s, sizes)
    np.testing.assert_allclose(p, poses)
    np.testing.assert_allclose(h, [29.0, 56.0])
    assert n_books_from_theta(17) == 3


@pytest.mark.parametrize("length", [0, 5, 8, 16])
def test_theta_of_the_wrong_length_is_refused(length):
    with pytest.raises(ValueError, match="5N"):
        unpack_theta(np.zeros(length))


def test_wrap_angle_is_modulo_pi_into_half_open_range():
    np.testing.assert_allclose(
        wrap_angle(np.array([0.0, np.pi, 2.0, -2.0])), [0.0, 0.0, 2.0 - np.pi, -2.0 + np.pi]
    )
    assert -np.pi / 2 <= wrap_angle(np.pi / 2) < np.pi / 2


@pytest.mark.parametrize("bad", [0.0, -3.0, float("nan"), float("inf")])
def test_books_and_shelves_reject_bad_sizes(bad):
    with pytest.raises(ValueError, match="width"):
        Book(bad, 50.0)
    with pytest.raises(ValueError, match="height"):
        Shelf(176.0, bad)
