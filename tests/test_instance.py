import json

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
