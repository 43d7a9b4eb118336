import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bookshelf_env import Tolerances, verify
from solvers.constructive import constructive_placement


def test_the_settled_before_scene_passes_in_at_least_99_percent(instances):
    passed = [verify(inst, inst.before_placement).success for inst in instances]
    assert np.mean(passed) >= 0.99


def test_the_constructive_baseline_always_succeeds(instances):
    for inst in instances:
        placement = constructive_placement(inst)
        verdict = verify(inst, placement)
        assert verdict.success, (inst.to_dict(), verdict.violations)


def test_a_clean_placement_succeeds_with_no_violations(upright_scene):
    instance, placement = upright_scene
    verdict = verify(instance, placement)
    assert verdict.success and verdict.feasible and verdict.stable
    assert verdict.violations == ()
    assert verdict.cost == 0.0


def test_a_three_px_overlap_is_rejected(upright_scene):
    instance, placement = upright_scene
    p = placement.copy()
    p[3, 0] = p[2, 0] + (25 + 30) / 2 - 3.0  # in-hand book pushed 3 px into book 2
    verdict = verify(instance, p)
    assert not verdict.success and not verdict.feasible
    overlaps = [v for v in verdict.violations if v.kind == "overlap"]
    assert [v.books for v in overlaps] == [(2, 3)]
    assert overlaps[0].amount == pytest.approx(3.0)


def test_a_book_outside_the_shelf_is_rejected(upright_scene):
    instance, placement = upright_scene
    p = placement.copy()
    p[3, 0] = 88.0  # half of the 30 px book beyond the right wall
    verdict = verify(instance, p)
    assert not verdict.feasible
    assert ("outside_shelf", (3,)) in {(v.kind, v.books) for v in verdict.violations}


def test_a_book_floating_five_px_is_rejected(upright_scene):
    instance, placement = upright_scene
    p = placement.copy()
    p[1, 1] += 5.0
    verdict = verify(instance, p)
    assert not verdict.success
    assert {(v.kind, v.books) for v in verdict.violations} == {("not_on_floor", (1,))}  # physics skipped
    kinds = {(v.kind, v.books) for v in verify(instance, p, physics="always").violations}
    assert ("not_on_floor", (1,)) in kinds
    assert ("moved_by_physics", (1,)) in kinds  # it falls the 5 px


def test_an_upside_down_book_is_rejected(upright_scene):
    instance, placement = upright_scene
    p = placement.copy()
    p[0, 2] = np.pi  # the same rectangle, but the model requires cos θ >= 0
    verdict = verify(instance, p)
    assert not verdict.feasible
    assert [v.books for v in verdict.violations if v.kind == "upside_down"] == [(0,)]


def test_a_book_that_tips_over_is_unstable(upright_scene):
    instance, placement = upright_scene
    p = placement.copy()
    # Tilt the in-hand book 0.5 rad to the right, on one corner on the floor: feasible, but it falls.
    from bookshelf_env.geometry import vertices

    v = vertices([[30.0, 70.0]], [[0.0, 0.0, -0.5]])[0]
    p[3] = (24.0 - v[:, 0].min(), -v[:, 1].min(), -0.5)
    verdict = verify(instance, p)
    assert verdict.feasible, verdict.violations
    assert not verdict.stable
    assert {"moved_by_physics", "turned_by_physics"} & verdict.kinds()


def test_objective_drops_the_constant_and_cost_is_the_displacement(instances):
    inst = instances[0]
    verdict = verify(inst, np.vstack([inst.stored_poses, inst.before_placement[-1]]))
    theta = inst.theta.reshape(-1)[:15].reshape(3, 5)
    constant = np.sum(theta[:, :2] ** 2) + np.sum(np.cos(theta[:, 2]) ** 2)
    assert verdict.objective == pytest.approx(-constant)
    assert verdict.cost == pytest.approx(0.0)


@pytest.mark.parametrize("shape", [(3, 3), (4, 2), (12,), (5, 3)])
def test_a_placement_of_the_wrong_shape_is_a_clear_error(upright_scene, shape):
    instance, _ = upright_scene
    with pytest.raises(ValueError, match="shape \\(4, 3\\)"):
        verify(instance, np.zeros(shape))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_placements_are_a_clear_error(upright_scene, bad):
    instance, placement = upright_scene
    p = placement.copy()
    p[2, 1] = bad
    with pytest.raises(ValueError, match="finite"):
        verify(instance, p)


def test_tolerances_are_validated():
    with pytest.raises(ValueError, match="overlap_px"):
        Tolerances(overlap_px=-1.0)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (4, 3), elements=st.floats(allow_nan=True, allow_infinity=True, width=64)))
def test_verify_never_crashes_on_any_placement(placement):
    from bookshelf_env import Book, Instance, Shelf

    instance = Instance(
        Shelf(),
        (Book(20, 60), Book(30, 80), Book(25, 70)),
        np.array([[-70.0, 30.0, 0.0], [-30.0, 40.0, 0.0], [10.0, 35.0, 0.0]]),
        Book(30, 70),
    )
    if not np.all(np.isfinite(placement)):
        with pytest.raises(ValueError, match="placement"):
            verify(instance, placement)
        return
    verdict = verify(instance, placement)
    assert verdict.success == (verdict.feasible and verdict.stable)
    assert verdict.cost >= 0 and not np.isnan(verdict.objective)
    if np.abs(placement[:, :2]).max() > 1e4:
        assert not verdict.success and "outside_shelf" in verdict.kinds()


def test_a_masked_placement_is_refused():
    from bookshelf_env import TEST_SEED_OFFSET, sample_instance
    from solvers.constructive import constructive_placement

    inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET))
    good = constructive_placement(inst)
    assert verify(inst, np.ma.masked_array(good, mask=False)).success  # no entry masked: plain numbers
    with pytest.raises(ValueError, match="masked"):
        verify(inst, np.ma.masked_array(good, mask=np.eye(len(good), 3, dtype=bool)))
