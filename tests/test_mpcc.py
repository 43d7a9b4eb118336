"""MPCC solver and SolverPolicy on small fixed scenes: solved, infeasible, re-solved, misused."""

from __future__ import annotations

import time

import numpy as np
import pytest

from bookplace import SolverPolicy
from bookshelf_env.env import action_to_placement
from bookshelf_env.geometry import Book, Shelf
from bookshelf_env.instance import Instance
from bookshelf_env.verify import verify
from solvers.model import ModelConfig
from solvers.mpcc import MPCCSettings, MPCCSolver
from solvers.result import SolveResult
from tests.scenes import STORED_POSES
from tests.scenes import easy_instance as _easy


def _too_narrow() -> Instance:
    """Stored books 3 x 20 px plus an in-hand book of 25 px on an 80 px shelf: no room."""
    poses = np.array([[-28.0, 40.0, 0.0], [0.0, 30.0, 0.0], [28.0, 35.0, 0.0]])
    return Instance(
        Shelf(80.0, 110.0),
        (Book(20, 80), Book(20, 60), Book(20, 70)),
        poses,
        Book(25, 70),
        before_placement=np.vstack([poses, [0.0, 35.0, 0.0]]),
    )


@pytest.fixture(scope="module")
def solver() -> MPCCSolver:
    return MPCCSolver(MPCCSettings(time_limit=5.0))


def test_trivially_feasible_scene_is_solved_and_verified(solver):
    inst = _easy()
    result = solver.solve(inst, "manual")
    assert result.found, result
    assert result.placement.shape == (4, 3)
    assert result.max_violation < 1e-3
    assert result.binaries.sum() == 4
    verdict = verify(inst, result.placement)
    assert verdict.success, verdict.violations
    assert verdict.objective == pytest.approx(result.objective, abs=1e-2)
    assert result.wall_time > 0 and result.iterations > 0


def test_in_hand_book_that_cannot_fit_gives_found_false_not_an_exception(solver):
    for guess in ("manual", "zero"):
        result = solver.solve(_too_narrow(), guess)
        assert not result.found
        assert result.placement is None
        assert result.status and result.wall_time > 0


def test_build_once_and_resolve_gives_the_same_answer_as_a_fresh_build(solver):
    first = solver.solve(_easy(), "manual")
    solver.solve(_easy(in_hand_x=-80.0), "theta")  # another instance in between
    again = solver.solve(_easy(), "manual")
    fresh = MPCCSolver(MPCCSettings(time_limit=5.0)).solve(_easy(), "manual")
    np.testing.assert_allclose(again.x, first.x, atol=1e-9)
    np.testing.assert_allclose(fresh.x, first.x, atol=1e-9)


def test_warm_start_from_the_optimum_takes_few_iterations(solver):
    cold = solver.solve(_easy(), "manual")
    warm = solver.solve(_easy(), cold)
    assert warm.found
    assert warm.iterations <= min(10, cold.iterations)  # primal-dual warm start
    np.testing.assert_allclose(warm.placement, cold.placement, atol=1e-3)


def test_symmetric_wall_and_bound_big_m_options_solve_the_easy_scene():
    config = ModelConfig(right_wall="symmetric", big_m_rule="bounds")
    result = MPCCSolver(MPCCSettings(time_limit=5.0), config).solve(_easy(), "manual")
    assert result.found and verify(_easy(), result.placement).success


def test_misuse_raises_but_failure_does_not(solver):
    with pytest.raises(ValueError, match="guess"):
        solver.solve(_easy(), "nonsense")
    with pytest.raises(ValueError, match="before_placement"):
        solver.solve(Instance.from_theta(_easy().theta), "manual")
    bad = np.zeros(5)
    with pytest.raises(ValueError):
        solver.solve(_easy(), bad)
    with pytest.raises(ValueError, match="NaN"):
        solver.solve(_easy(), np.full((4, 3), np.nan))
    with pytest.raises(ValueError, match="plugin"):
        MPCCSettings(plugin="no_such_solver")
    with pytest.raises(ValueError, match="max_iter"):
        MPCCSettings(max_iter=0)
    with pytest.raises(ValueError, match="casadi rejected"):
        MPCCSolver(MPCCSettings(plugin_options={"ipopt.no_such_option": 1})).solve(_easy(), "zero")


def test_iteration_cap_is_a_failed_solve_with_status():
    result = MPCCSolver(MPCCSettings(max_iter=3)).solve(_easy(), "zero")
    assert isinstance(result, SolveResult) and not result.found
    assert "Maximum_Iterations" in result.status


def test_policy_predicts_an_action_and_manual_guess_needs_the_instance(solver):
    inst = _easy()
    obs = inst.theta.astype(np.float32)
    manual = SolverPolicy(solver, guess="manual")
    with pytest.raises(ValueError, match="privileged"):
        manual.predict(obs)
    action, state = manual.predict(obs, instance=inst)
    assert state is None and action.shape == (12,) and action.dtype == np.float32
    placement = action_to_placement(action, inst.shelf, 3)
    np.testing.assert_allclose(placement, manual.last_result.placement, atol=1e-3)
    batch, _ = SolverPolicy(solver, guess="theta").predict(np.stack([obs, obs]))
    assert batch.shape == (2, 12)
    with pytest.raises(ValueError, match="does not match"):
        manual.predict(obs, instance=_too_narrow())


def test_policy_counts_trials_over_proposed_candidates(solver):
    class TwoGuesses:
        def propose(self, theta, k):
            return ["zero", "theta"][:k]

    result = SolverPolicy(solver, proposer=TwoGuesses(), k=2).solve(_easy())
    assert result.found and result.trials == 2


def test_other_casadi_plugins_can_be_named():
    settings = MPCCSettings(plugin="sqpmethod", plugin_options={"hessian_approximation": "limited-memory"})
    result = MPCCSolver(settings).solve(_easy(), "manual")
    assert result.found and result.max_violation < 1e-3, result


def test_generated_instances_are_solved_from_the_manual_guess(solver):
    from bookshelf_env.generator import sample_instance

    for seed in (1, 2, 3):
        inst = sample_instance(np.random.default_rng(seed))
        result = solver.solve(inst, "manual")
        assert result.found and result.max_violation < 1e-3, (seed, result)
        assert verify(inst, result.placement).feasible


def test_policy_tries_candidates_in_rank_order_and_stops_at_the_first_verified():
    inst = _easy()
    good = np.vstack([STORED_POSES, [60.0, 35.0, 0.0]])
    bad = np.vstack([STORED_POSES, [-60.0, 35.0, 0.0]])  # the in-hand book inside book 0

    class Recording:
        def __init__(self):
            self.seen = []

        def solve(self, instance, guess, trial=1):
            time.sleep(0.001)  # the wall time it reports is spent
            self.seen.append(guess)
            placement = {"bad": bad, "good": good}.get(guess)
            return SolveResult(
                placement is not None, placement, 0.0, guess, trials=trial, wall_time=0.001, solver_time=0.001
            )

    class Ranked:
        def propose(self, theta, k):
            return ["bad", "none", "good", "never"][:k]

    solver = Recording()
    result = SolverPolicy(solver, proposer=Ranked(), k=4, stop_on="verify").solve(inst)
    assert solver.seen == ["bad", "none", "good"]
    assert result.trials == 3 and verify(inst, result.placement).success
    assert result.wall_time >= 0.003  # covers the solves (and the verifications)
    claimed = SolverPolicy(Recording(), proposer=Ranked(), k=4).solve(inst)  # the paper's rule, the default
    assert claimed.trials == 1 and not verify(inst, claimed.placement).success


def test_a_proposer_with_nothing_to_offer_is_a_failed_solve_not_a_crash():
    class Empty:
        def propose(self, theta, k):
            return []

    result = SolverPolicy(MPCCSolver(), proposer=Empty(), k=3).solve(_easy())
    assert not result.found and result.placement is None and result.trials == 0
    assert result.status == "no candidates proposed"
