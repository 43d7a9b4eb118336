import json
import re

import numpy as np
import pytest

from bookshelf_env import Instance, Shelf


def test_json_round_trip_keeps_everything(instances):
    for instance in instances[:20]:
        data = json.loads(json.dumps(instance.to_dict()))
        assert set(data) == {"shelf", "stored", "in_hand", "before_placement"}
        assert set(data["stored"][0]) == {"width", "height", "x", "y", "theta"}
        assert Instance.from_dict(data) == instance


def test_from_theta_rebuilds_what_the_observation_carries(instances):
    instance = instances[0]
    rebuilt = Instance.from_theta(instance.theta, instance.shelf)
    np.testing.assert_allclose(rebuilt.theta, instance.theta)
    assert rebuilt.before_placement is None
    assert rebuilt.stored == instance.stored and rebuilt.in_hand == instance.in_hand


def test_malformed_dicts_name_what_is_missing(instances):
    data = instances[0].to_dict()
    del data["in_hand"]
    with pytest.raises(ValueError, match="in_hand"):
        Instance.from_dict(data)


def test_instances_are_immutable(instances):
    with pytest.raises(ValueError):
        instances[0].stored_poses[0, 0] = 1.0


def test_before_placement_must_have_n_plus_one_rows(upright_scene):
    instance, _ = upright_scene
    with pytest.raises(ValueError, match="N\\+1"):
        Instance(Shelf(), instance.stored, instance.stored_poses, instance.in_hand, np.zeros((3, 3)))


# sizes pymunk cannot simulate (a 2 px book has a zero moment of inertia with the 1 px corner
# rounding; 1e308 overflows) are refused with the field's name, on every way in
@pytest.mark.parametrize(("column", "field", "value"), [
    (4, "Book.width", 2.0), (4, "Book.width", 1e308), (3, "Book.height", 9.9), (16, "Book.width", 1001.0),
    (0, r"stored_poses\[0\] x", 1e308), (1, r"stored_poses\[0\] y", -2e4),
])  # fmt: skip
def test_sizes_and_poses_outside_the_physics_range_are_refused(instances, column, field, value):
    theta = instances[0].theta.copy()
    theta[column] = value
    with pytest.raises(ValueError, match=field):
        Instance.from_theta(theta)
    data = instances[0].to_dict()
    if column == 16:
        data["in_hand"]["width"] = value
    else:
        data["stored"][0][{0: "x", 1: "y", 3: "height", 4: "width"}[column]] = value
    with pytest.raises(ValueError, match=field):
        Instance.from_dict(data)


def test_the_size_range_is_the_one_the_generator_draws_from():
    from bookshelf_env import GeneratorConfig
    from bookshelf_env.geometry import BOOK_SIZE_RANGE_PX, Book

    Book(*BOOK_SIZE_RANGE_PX)  # both ends are valid
    with pytest.raises(ValueError, match="GeneratorConfig.width_range"):
        GeneratorConfig(width_range=(2, 40))
    with pytest.raises(ValueError, match="Shelf.width"):
        Shelf(1e308, 110.0)


def test_a_placement_of_huge_coordinates_is_judged_not_simulated(instances):
    from bookshelf_env import verify

    inst = instances[0]
    placement = np.vstack([inst.stored_poses, [0.0, 35.0, 0.0]])
    placement[0, 0] = 1e308
    verdict = verify(inst, placement)
    assert not verdict.success and "outside_shelf" in verdict.kinds()


@pytest.mark.parametrize(
    "field, value, says",
    [("shelf", None, "Instance.shelf"), ("shelf", "176x110", "Instance.shelf"), ("stored", (1,), "stored[0]"),
     ("stored", "ab", "sequence of Book"), ("in_hand", (20, 60), "Instance.in_hand")],
)  # fmt: skip
def test_an_instance_of_the_wrong_parts_is_refused_naming_the_part(field, value, says):
    from bookshelf_env import Book, Instance, Shelf

    parts = {
        "shelf": Shelf(),
        "stored": (Book(20, 60),),
        "stored_poses": [[0.0, 30.0, 0.0]],
        "in_hand": Book(20, 60),
    }
    with pytest.raises(ValueError, match=re.escape(says)):
        Instance(**{**parts, field: value})


def test_masked_poses_are_refused_not_read_through_their_mask():
    from bookshelf_env import Book, Instance, Shelf

    poses = np.ma.masked_array([[0.0, 30.0, 0.0]], mask=[[True, False, False]])
    with pytest.raises(ValueError, match="masked"):
        Instance(Shelf(), (Book(20, 60),), poses, Book(20, 60))
