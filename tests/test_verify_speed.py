"""verify after issue 29 (its world built with chipmunk's C API) against verify before it (bc168af,
a fresh ``ShelfWorld`` per check): the same verdicts bit for bit, in any order of calls."""

import numpy as np
import pytest

from bookplace.evaluation.placements import PLACEMENT_FAMILIES, placement_mix
from bookshelf_env import Shelf, Tolerances, Verdict, verify
from bookshelf_env.physics import (
    PhysicsConfig,
    RestStop,
    ShelfWorld,
    _checked_quickly,
    _chipmunk,
    _Scene,
    checked_bodies,
    stability_report,
)
from tests.reference_verify import shelfworld_stability_report, shelfworld_verify

INSTANCES = 30  # per N: each with every family of placements


def identical(a: Verdict, b: Verdict) -> bool:
    """Every field (violation amounts, objective, cost, the report's arrays exactly) and the frames."""
    frames = [None if v.stability is None else v.stability.frames for v in (a, b)]
    return a == b and frames[0] == frames[1]


@pytest.fixture(scope="module", params=[2, 3, 5], ids=lambda n: f"N={n}")
def mix(request):
    return placement_mix(INSTANCES * len(PLACEMENT_FAMILIES), seed=5_000, n_books=request.param)


def test_verify_gives_the_fresh_shelfworlds_verdict_bit_for_bit(mix):
    kinds, outcomes = set(), set()
    for name, inst, p in mix:
        for physics in ("if_feasible", "always"):
            before, now = shelfworld_verify(inst, p, physics=physics), verify(inst, p, physics=physics)
            assert identical(before, now), (name, physics, before.violations, now.violations)
        kinds |= now.kinds()
        outcomes.add((now.feasible, now.stable))
    # the mix holds verified, geometrically failing and physically failing placements
    assert {(True, True), (False, False), (True, False)} <= outcomes
    assert {"moved_by_physics", "overlap"} <= kinds


def test_other_tolerances_and_the_full_settle_agree_too(mix):
    for tol in (Tolerances.v1(), Tolerances(early_stop=False), Tolerances(settle_time=0.25)):
        for _, inst, p in mix[::4]:
            assert identical(shelfworld_verify(inst, p, tol), verify(inst, p, tol))


def test_calls_in_any_order_give_the_same_verdicts():
    """A, then B, then A again, with different N and shelves interleaved: each verdict is the one a
    fresh ShelfWorld gives, and repeating a call repeats it exactly."""
    mixes = {n: placement_mix(2 * len(PLACEMENT_FAMILIES), seed=7_000, n_books=n) for n in (2, 3, 5)}
    order = [(n, k) for k in range(len(mixes[3])) for n in (3, 5, 2)]
    order += order[::-1]
    first: dict[tuple[int, int], Verdict] = {}
    for n, k in order:
        _, inst, p = mixes[n][k]
        now = verify(inst, p)
        if (n, k) in first:
            assert identical(first[(n, k)], now)
        else:
            assert identical(shelfworld_verify(inst, p), now)
            first[(n, k)] = now
    assert len({mixes[n][0][1].shelf for n in mixes}) == 3  # three shelves


def test_the_c_world_is_the_shelfworld_state_by_state():
    """The state after every frame and floor contact at the end (also of books in the air) equal
    ShelfWorld's, stepped through pymunk's Space.step."""
    mix = placement_mix(3 * len(PLACEMENT_FAMILIES), seed=9_000, n_books=4)
    lifted = [(name, inst, p + [0.0, 30.0, 0.0]) for name, inst, p in mix[::3]]  # dropped from 30 px
    in_air = 0
    for _, inst, p in mix + lifted:
        sizes, poses = checked_bodies(inst.sizes, p)
        world = ShelfWorld(inst.shelf, sizes, poses)
        with _Scene(inst.shelf, sizes, poses, PhysicsConfig()) as scene:
            assert np.array_equal(scene.read(), world.state())
            for frame in range(20):
                world.step_frame()
                for _ in range(world.config.substeps):
                    scene_step(scene)
                assert np.array_equal(scene.read(), world.state()), frame
                if frame in (2, 19):
                    touching = world.on_floor()
                    assert np.array_equal(scene.on_floor(), touching)
                    in_air += int((~touching).sum())
    assert in_air > 0  # some books were off the floor when compared


def scene_step(scene: _Scene) -> None:
    cfg = scene.config
    _chipmunk.cpSpaceStep(scene.space, cfg.frame_dt / cfg.substeps)


def test_the_stability_report_equals_the_shelfworld_one_with_and_without_a_stop():
    for _, inst, p in placement_mix(2 * len(PLACEMENT_FAMILIES), seed=11_000):
        for stop in (None, RestStop(3.0, 0.1), RestStop(3.0, 0.1, displacement_limits=(4.0,) * 4)):
            before = shelfworld_stability_report(inst.shelf, inst.sizes, p, stop=stop)
            now = stability_report(inst.shelf, inst.sizes, p, stop=stop)
            assert now == before and now.frames == before.frames


def test_the_quick_input_check_is_checked_bodies():
    rng = np.random.default_rng(3)
    for _ in range(200):
        sizes = rng.uniform(10, 90, (4, 2))
        poses = rng.uniform([-100, -20, -12], [100, 120, 12], (4, 3))
        for a, b in zip(_checked_quickly(sizes, poses), checked_bodies(sizes, poses), strict=True):
            assert np.array_equal(a, b)
    bad = [
        (np.full((2, 2), 5.0), np.zeros((2, 3))),  # too small
        (np.full((2, 2), 20.0), np.array([[0.0, 0.0, np.nan], [0.0, 0.0, 0.0]])),
        (np.full((2, 2), 20.0), np.array([[2e4, 0.0, 0.0], [0.0, 0.0, 0.0]])),
        (np.full((2, 2), 20.0), np.zeros((3, 3))),
        (np.zeros((0, 2)), np.zeros((0, 3))),
        ("ab", np.zeros((1, 3))),
    ]
    for sizes, poses in bad:
        with pytest.raises(ValueError) as quick:
            _checked_quickly(sizes, poses)
        with pytest.raises(ValueError) as reference:
            checked_bodies(sizes, poses)
        assert str(quick.value) == str(reference.value)


def test_a_scene_frees_its_c_objects_once():
    sizes, poses = checked_bodies(np.array([[20.0, 60.0]]), np.array([[0.0, 30.0, 0.0]]))
    scene = _Scene(Shelf(), sizes, poses, PhysicsConfig())
    scene.close()
    scene.close()  # a second close does nothing
    assert scene.space is None
