"""The fast verify (geometry first, early stop at rest) against the full 1 s settle: the same verdicts."""

import numpy as np
import pytest

from bookplace.evaluation.placements import PLACEMENT_FAMILIES, placement_mix
from bookshelf_env import Book, Instance, Shelf, Tolerances, verify
from bookshelf_env.geometry import floor_gap, outside_distance, penetration_depth, vertices
from bookshelf_env.physics import RestStop, ShelfWorld, stability_report
from bookshelf_env.verify import _geometry_violations, _pair_depths, _pairs
from tests.reference_verify import agree, legacy_verify, reference_verify

GEOMETRY = {"overlap", "outside_shelf", "not_on_floor", "upside_down"}
FRAMES = 60  # the full 1 s settle at 60 Hz
MOTION_PX, TURN_RAD = 0.03, 3e-3  # how far an early stop's final motion may be from the full run's


@pytest.fixture(scope="module")
def mix():
    """40 seeded instances, each with every family of placements (before, constructive, perturbed)."""
    return placement_mix(40 * len(PLACEMENT_FAMILIES), seed=0)


def _pairs_of(verdict):
    return {(v.kind, v.books) for v in verdict.violations}


def _close(fast, full):
    assert np.array_equal(fast.on_floor, full.on_floor)
    assert np.abs(fast.displacement - full.displacement).max() <= MOTION_PX
    assert np.abs(fast.rotation - full.rotation).max() <= TURN_RAD


def test_fast_verify_gives_the_full_settles_verdict_on_every_placement(mix):
    kinds, early = set(), 0
    for name, inst, p in mix:
        full, fast = reference_verify(inst, p), verify(inst, p)
        assert fast.success == full.success, (name, full.violations, fast.violations)
        assert fast.feasible == full.feasible
        assert agree(full, fast)
        kinds |= full.kinds()
        if full.feasible:
            assert fast.stable == full.stable and _pairs_of(fast) == _pairs_of(full), name
            _close(fast.stability, full.stability)
            early += fast.stability.frames < FRAMES
        else:  # documented: only the geometric violations, no stability test
            assert fast.violations == tuple(v for v in full.violations if v.kind in GEOMETRY)
            assert not fast.stable and fast.stability is None
        assert (fast.objective, fast.cost) == (full.objective, full.cost)
    assert {"moved_by_physics", "turned_by_physics", "overlap", "not_on_floor"} <= kinds  # the mix fails
    assert early >= 0.8 * sum(verify(i, p).feasible for _, i, p in mix)  # and the fast path is used


def test_the_early_stop_alone_keeps_every_verdict_also_on_infeasible_placements(mix):
    for name, inst, p in mix:
        full, fast = reference_verify(inst, p), verify(inst, p, physics="always")
        assert fast.stable == full.stable and _pairs_of(fast) == _pairs_of(full), name
        if full.stability is not None:
            _close(fast.stability, full.stability)


def test_without_the_shortcuts_verify_is_exactly_what_it_was(mix):
    # legacy_verify is the code before the fast path: scalar geometry, a Python frame loop
    for _, inst, p in mix[::3]:
        assert legacy_verify(inst, p) == reference_verify(inst, p)


def test_raw_stepping_is_bitwise_the_frame_loop(mix):
    for _, inst, p in mix[::7]:
        world = ShelfWorld(inst.shelf, inst.sizes, p)
        for _ in range(FRAMES):
            world.step_frame()
        report = stability_report(inst.shelf, inst.sizes, p)
        assert report.frames == FRAMES
        assert np.array_equal(report.final_poses, world.poses())
        assert np.array_equal(report.on_floor, world.on_floor())


def test_vectorised_geometry_gives_the_same_numbers():
    rng = np.random.default_rng(0)
    sizes = rng.uniform(10, 40, (5, 2)) * [1, 2.5]
    shelf = Shelf()
    for _ in range(200):
        poses = rng.uniform([-100, -20, -4], [100, 120, 4], (5, 3))
        verts = vertices(sizes, poses)
        first, second = _pairs(5)
        expected = [penetration_depth(verts[i], verts[k]) for i, k in zip(first, second, strict=True)]
        assert _pair_depths(verts, first, second).tolist() == expected
    inst = Instance(shelf, tuple(Book(w, h) for w, h in sizes[:4]), poses[:4], Book(*sizes[4]))
    found = _geometry_violations(inst, poses, Tolerances(overlap_px=0, outside_px=0, floor_gap_px=0))
    beyond = [v.amount for v in found if v.kind == "outside_shelf"]
    assert beyond == [outside_distance(v, shelf) for v in verts if outside_distance(v, shelf) > 0]
    gaps = [v.amount for v in found if v.kind == "not_on_floor"]
    assert gaps == [floor_gap(v) for v in verts if floor_gap(v) > 0]


def test_a_book_creeping_off_a_balance_is_not_taken_for_at_rest():
    # A book leaning on the right wall that starts to slide slowly: for a few frames it moves less
    # than 1e-3 px a frame, then speeds up and slides 0.93 px in the full second.
    stored = (Book(36, 71), Book(33, 79), Book(14, 83))
    poses = np.array([[-57.6, 35.5, 0.0], [-10.7, 39.5, 0.0], [75.02167685, 42.07718744, -0.14638213]])
    inst = Instance(Shelf(), stored, poses, Book(31, 88))
    p = np.vstack([poses, [33.7, 44.0, 0.0]])
    full = stability_report(inst.shelf, inst.sizes, p)
    fast = stability_report(inst.shelf, inst.sizes, p, stop=RestStop(3.0, 0.1))
    assert full.displacement[2] > 0.9
    _close(fast, full)
    # Without the "not speeding up" test (still_px as large as rest_px) it would stop at frame 5.
    blind = stability_report(inst.shelf, inst.sizes, p, stop=RestStop(3.0, 0.1, still_px=1e-3))
    assert blind.frames == 5 and full.displacement[2] - blind.displacement[2] > 0.5


def test_a_book_near_a_limit_keeps_the_run_going():
    world_sizes = np.array([[30.0, 70.0]])
    start = np.array([[0.0, 35.0 + 2.0, 0.0]])  # 2 px above the floor: it drops about 2 px and rests
    full = stability_report(Shelf(), world_sizes, start)
    moved = float(full.displacement[0])
    at_limit = stability_report(Shelf(), world_sizes, start, stop=RestStop(moved, 0.1))
    assert at_limit.frames == FRAMES
    away = stability_report(Shelf(), world_sizes, start, stop=RestStop(moved + 0.5, 0.1))
    assert away.frames < FRAMES
    _close(away, full)


def test_the_full_report_and_the_full_settle_stay_available(upright_scene):
    instance, placement = upright_scene
    p = placement.copy()
    p[1, 1] += 5.0  # floats 5 px: infeasible, and physics would drop it
    fast = verify(instance, p)
    assert fast.kinds() == {"not_on_floor"} and fast.stability is None and not fast.stable
    always = verify(instance, p, physics="always")
    assert {"not_on_floor", "moved_by_physics"} == always.kinds() and always.stability.frames < FRAMES
    full = verify(instance, p, Tolerances(early_stop=False), physics="always")
    assert full.stability.frames == FRAMES and _pairs_of(full) == _pairs_of(always)


def test_bad_modes_and_settings_are_clear_errors(upright_scene):
    instance, placement = upright_scene
    with pytest.raises(ValueError, match="physics"):
        verify(instance, placement, physics="never")
    with pytest.raises(ValueError, match="early_stop"):
        Tolerances(early_stop=1)
    with pytest.raises(ValueError, match="rest_frames"):
        RestStop(3.0, 0.1, rest_frames=0)
    with pytest.raises(ValueError, match="margin_px"):
        RestStop(3.0, 0.1, margin_px=-1.0)
