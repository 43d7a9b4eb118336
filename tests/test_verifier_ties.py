"""BookPlace-v1's verifier (issue 14): the ties of v0 settled, every other verdict and v0 itself kept.

The scenes are solver placements from the measurement in BENCHMARKS.md ("The verifier's ties
(issue 14)"), on generated test instances, so they are the cases the rules were decided on.
"""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from bookshelf_env import TOLERANCE_PRESETS, Tolerances, sample_instance, verify
from bookshelf_env.env import BookPlaceEnv, placement_to_action
from bookshelf_env.physics import RestStop, stability_report
from solvers.model import ModelConfig
from solvers.mpcc import MPCCSolver

# MPCC (manual guess) placements on test seeds; the comments say what physics does to them.
SETTLING = (  # stored book 3, 18 × 87 px, tilted 0.043 rad, falls flat: its centre moves 3.06 px
    1000235,
    [
        [-67.65194328211811, 40.50000002067764, 6.430389212253476e-18],
        [-12.659630968024338, 28.00000036759088, 2.9901114945289213e-14],
        [35.37692624789219, 32.00000003258322, 2.2966889488899075e-16],
        [9.846589334437086, 44.582502719732105, 0.04252649715594344],
    ],
)
SLIDING = (  # book 1 leans at 0.55 rad on 0.01 book-book friction and slides 3.29 px
    1000033,
    [
        [-58.50000002535476, 13.500000020632324, -1.5707963265448606],
        [5.144018782846148, 42.07096429122914, -0.5472248974072339],
        [36.50000089982411, 26.499999990517757, -4.012991339424131e-13],
        [70.50000087994171, 28.545564250061567, -7.428010568925901e-14],
    ],
)


def _scene(case):
    seed, placement = case
    return sample_instance(np.random.default_rng(seed)), np.array(placement)


def test_the_presets_are_v0_and_v1():
    assert TOLERANCE_PRESETS["v0"] == Tolerances() == Tolerances.preset("v0")
    v1 = Tolerances.preset("v1")
    assert (
        v1 == Tolerances.v1()
        and v1.floor_gap_px == pytest.approx(1.501)
        and v1.flat_sin == pytest.approx(0.051)
    )
    assert Tolerances().displacement_limits(np.ones((2, 2)) * 20, np.zeros((2, 3))) is None
    with pytest.raises(ValueError, match="unknown tolerance preset"):
        Tolerances.preset("v2")
    with pytest.raises(ValueError, match="flat_sin"):
        Tolerances(flat_sin=1.5)
    with pytest.raises(ValueError, match="settling_margin_px"):
        Tolerances(settling_margin_px=-1.0)


def test_v1_limits_only_books_near_flat_by_their_own_tilt():
    sizes = np.array([[18.0, 87.0], [14.0, 90.0], [30.0, 60.0], [30.0, 60.0]])
    poses = np.array([[0, 0, 0.0425], [0, 0, -0.547], [0, 0, 0.0], [0, 0, np.pi / 2 - 0.03]])
    limits = Tolerances.v1().displacement_limits(sizes, poses)
    half_diagonal = np.hypot(18, 87) / 2
    assert limits[0] == pytest.approx(1.501 + 0.0425 * half_diagonal + 1.0)  # upright, tilted
    assert limits[1] == 3.0  # leaning: the v0 limit
    assert limits[2] == 3.0  # exactly upright: falling flat moves it no more than δ + 1 < 3
    assert limits[3] == pytest.approx(1.501 + 0.03 * np.hypot(30, 60) / 2 + 1.0)  # lying, tilted


def test_a_tilted_upright_book_falling_flat_is_a_v0_failure_and_a_v1_success():
    inst, placement = _scene(SETTLING)
    v0 = verify(inst, placement)
    assert not v0.success and v0.kinds() == {"moved_by_physics"}
    assert [v.books for v in v0.violations] == [(3,)] and 3.0 < v0.violations[0].amount < 3.2
    assert verify(inst, placement, Tolerances.v1()).success


def test_a_leaning_book_that_slides_fails_in_v1_too():
    inst, placement = _scene(SLIDING)
    for tol in (Tolerances(), Tolerances.v1()):
        verdict = verify(inst, placement, tol)
        assert not verdict.success and ("moved_by_physics" in verdict.kinds()), tol


def test_a_floor_gap_at_solver_tolerance_passes_v1_only(upright_scene):
    inst, placement = upright_scene
    p = placement.copy()
    p[3, 1] = 35.0 + 1.5002  # the MPCC's optimal points sit δ + 2e-4 above the floor
    v0 = verify(inst, p)
    assert not v0.success and v0.kinds() == {"not_on_floor"}
    assert verify(inst, p, Tolerances.v1()).success
    p[3, 1] = 35.0 + 1.6  # beyond solver tolerance: rejected by both
    assert {verify(inst, p, tol).success for tol in (Tolerances(), Tolerances.v1())} == {False}


def test_v1s_early_stop_keeps_its_verdict(instances):
    full_run = dataclasses.replace(Tolerances.v1(), early_stop=False)
    scenes = [(inst, inst.before_placement) for inst in instances[:20]] + [_scene(SETTLING), _scene(SLIDING)]
    for inst, placement in scenes:
        assert verify(inst, placement, Tolerances.v1()).success == verify(inst, placement, full_run).success


def test_per_book_limits_equal_to_the_scalar_one_are_bitwise_v0(instances):
    for inst in instances[:10]:
        n = inst.n_books + 1
        scalar = stability_report(inst.shelf, inst.sizes, inst.before_placement, stop=RestStop(3.0, 0.1))
        per_book = RestStop(3.0, 0.1, displacement_limits=(3.0,) * n)
        assert stability_report(inst.shelf, inst.sizes, inst.before_placement, stop=per_book) == scalar
    with pytest.raises(ValueError, match="displacement_limits"):
        RestStop(3.0, 0.1, displacement_limits=(float("nan"),))


def test_tolerances_v1_judges_with_v1_and_v0_stays_v0():
    """BookPlace-v1 was this env with tolerances="v1"; the id is retired (issue 27), the preset stays."""
    inst, placement = _scene(SETTLING)
    action = placement_to_action(placement, inst.shelf)
    rewards = {}
    for version in ("v0", "v1"):
        env = gym.make("BookPlace-v0", tolerances=version)
        env.reset(options={"instance": inst})
        _, rewards[version], *_, info = env.step(action)
        assert info["success"] == (version == "v1")
    assert rewards["v0"] == -2.0 and -1.0 <= rewards["v1"] <= 0.0
    assert gym.make("BookPlace-v0", tolerances="v1").unwrapped.tolerances == Tolerances.v1()
    assert BookPlaceEnv(tolerances="v0").tolerances == Tolerances()
    vec = gym.make_vec("BookPlaceVec-v0", 2, tolerances="v1")
    assert vec.envs[0].unwrapped.tolerances == Tolerances.v1()
    vec.close()
    assert "BookPlace-v1" not in gym.registry
    with pytest.raises(TypeError, match="tolerances"):
        BookPlaceEnv(tolerances=3)


def test_before_scenes_pass_and_the_papers_model_agrees_with_physics_as_measured(instances):
    """Pins the before-scene pass rate and the model-vs-physics agreement rate, measured here.

    Before-scenes: the generator's settled scenes pass both versions (measured 3000/3000 and
    400/400 under v0, 400/400 under v1). Agreement: of the placements the MPCC (the paper's model,
    manual guess) claims on seeds 0..23, the share verify accepts, measured 16 of 23 (0.70) under v0
    and v1, 260/325 (0.80) on the 400 test seeds. Below the band the verifier or the generator got
    stricter; above it the verifier stopped catching the model's known failures (phantom lean
    supports, sliding leans; physics-agreement.md).
    """
    v0, v1 = Tolerances(), Tolerances.v1()
    for tol in (v0, v1):
        passed = [verify(inst, inst.before_placement, tol).success for inst in instances[:100]]
        assert np.mean(passed) >= 0.99, tol
    solver = MPCCSolver(model_config=ModelConfig())
    agree = {"v0": [], "v1": []}
    for inst in instances[:24]:
        result = solver.solve(inst, "manual")
        if result.found:
            agree["v0"].append(verify(inst, result.placement, v0).success)
            agree["v1"].append(verify(inst, result.placement, v1).success)
    assert len(agree["v0"]) >= 18  # the model claims most of them (23 of 24 measured)
    rate = {name: float(np.mean(values)) for name, values in agree.items()}
    assert 0.5 <= rate["v0"] <= 0.92, rate
    assert rate["v0"] <= rate["v1"] <= 0.92, rate  # v1 only turns ties into passes
