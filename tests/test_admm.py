"""ADMM (MIQP block + NLP block) and Bonmin on small fixed scenes: consensus, the cap, misuse."""

from __future__ import annotations

import numpy as np
import pytest

from bookplace import SolverPolicy
from bookshelf_env import GeneratorConfig, sample_instance
from bookshelf_env.geometry import Book, Shelf
from bookshelf_env.instance import Instance
from bookshelf_env.verify import verify
from solvers.admm import MIQP_PARTS, ADMMSettings, ADMMSolver, miqp_rows, nlp_rows
from solvers.bonmin import BonminSettings, BonminSolver
from solvers.model import BookshelfModel, ModelConfig
from tests.scenes import easy_instance as _easy


def _easy_other_sizes() -> Instance:
    """Same layout, different book sizes: exercises the in-place Θ update of the SCIP model."""
    poses = np.array([[-60.0, 45.0, 0.0], [-25.0, 25.0, 0.0], [15.0, 40.0, 0.0]])
    return Instance(
        Shelf(),
        (Book(24, 90), Book(16, 50), Book(30, 80)),
        poses,
        Book(12, 60),
        before_placement=np.vstack([poses, [60.0, 30.0, 0.0]]),
    )


@pytest.fixture(scope="module")
def admm() -> ADMMSolver:
    return ADMMSolver()


def test_admm_reaches_consensus_on_an_easy_scene(admm):
    inst = _easy()
    result = admm.solve(inst, "manual")
    assert result.found, result
    assert result.status == "converged"
    assert result.extras["consensus_gap"] < 0.1  # max |x1 − x2|, px or unitless
    assert result.extras["residual"] <= admm.settings.tol
    assert result.max_violation < 1e-3
    assert result.trials == result.iterations >= 1
    np.testing.assert_array_equal(result.binaries, result.extras["miqp_binaries"])
    verdict = verify(inst, result.placement)
    assert verdict.success, verdict.violations
    shares = result.extras["miqp_share"] + result.extras["nlp_share"]
    assert shares == pytest.approx(1.0)


def test_admm_reuses_its_models_for_new_sizes(admm):
    admm.solve(_easy(), "manual")
    inst = _easy_other_sizes()
    result = admm.solve(inst, "manual")
    assert len(admm._built) == 1, "one model per (N, shelf)"
    assert result.found, result
    assert verify(inst, result.placement).success


def test_iteration_cap_ends_with_found_false():
    solver = ADMMSolver(ADMMSettings(max_iter=1, tol=1e-12))
    result = solver.solve(_easy(), "manual")
    assert not result.found
    assert result.status == "iteration cap"
    assert result.trials == 1 and result.placement is None
    assert result.extras["last_placement"].shape == (4, 3)


def test_the_finish_fixes_the_agreed_modes_where_the_physical_rows_stall_the_loop():
    """Seed 1_000_041 under the physical rows: the blocks agree on the modes, but the NLP block's
    relaxed z keeps a lean contact 0.1 px open, so the strict claim's loop stalls; the fixed-mode NLP
    solve closes it (admm_finish: the strict claim, then the finish)."""
    inst = sample_instance(np.random.default_rng(1_000_041), GeneratorConfig(n_books=3))
    physical = ModelConfig.physical()
    plain = ADMMSolver(ADMMSettings.strict(finish=False), model_config=physical).solve(inst, "manual")
    assert not plain.found and plain.status in ("stalled", "iteration cap")
    assert plain.extras["finish_status"] is None
    default = ADMMSolver(ADMMSettings.strict(), model_config=physical)
    assert default.finishes and not ADMMSolver().finishes  # on with the physical rows only
    finished = default.solve(inst, "manual")
    assert finished.found and finished.status == "finished", finished.status
    assert finished.max_violation <= 1e-3
    np.testing.assert_array_equal(finished.binaries, plain.binaries)  # the modes ADMM had agreed on
    assert verify(inst, finished.placement).success


def test_the_finish_leaves_a_converged_run_alone():
    result = ADMMSolver(ADMMSettings(finish=True)).solve(_easy(), "manual")
    assert result.status == "converged" and result.extras["finish_status"] is None


def test_admm_as_a_policy(admm):
    policy = SolverPolicy(admm, guess="manual")
    result = policy.solve(_easy())
    assert result.found and result.trials >= 1


def test_blocks_split_the_families_as_in_the_paper():
    model = BookshelfModel(3)
    x, theta = np.zeros(model.layout.n_vars), np.ones(model.theta_size)
    mi = miqp_rows(model, x, theta)
    assert not any(r.bilinear for r in mi)
    # the paper's rows have no K5 / L5 (the physical model's no-chain rows, also linear)
    assert {r.part for r in mi if r.family in "HIJKL"} == set(MIQP_PARTS) - {"K5", "L5"}
    assert not any(r.family in "CEF" or r.part in ("K1", "L1") for r in mi)
    nl = nlp_rows(model, x, theta)
    assert {r.family for r in nl} == set("ACEFHIJKL")
    assert any(r.part == "K1" for r in nl) and any(r.part == "L1" for r in nl)


def test_bonmin_solves_the_easy_scene():
    inst = _easy()
    result = BonminSolver(BonminSettings(time_limit=20.0)).solve(inst, "manual")
    assert result.found, result
    assert result.max_violation < 1e-3
    assert verify(inst, result.placement).success


@pytest.mark.parametrize(
    "field, value",
    [("rho", 0.0), ("gamma", 0.5), ("unit_scale", float("nan")), ("binary_scale", -1.0), ("max_iter", 0),
     ("max_iter", 2.5), ("tol", 0.0), ("exact_tol", -1.0), ("miqp_gap", 1.0), ("nlp_mode_sums", 1),
     ("finish", "yes"), ("miqp_time_limit", float("inf")), ("scip_params", 3), ("rho_max", 0.5),
     ("stall_iter", 0)],
)  # fmt: skip
def test_bad_admm_settings_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"ADMMSettings.{field}"):
        ADMMSettings(**{field: value})


@pytest.mark.parametrize("field, value", [("algorithm", "B-XX"), ("time_limit", 0.0), ("print_level", -1)])
def test_bad_bonmin_settings_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"BonminSettings.{field}"):
        BonminSettings(**{field: value})


def test_manual_guess_without_before_scene_is_misuse(admm):
    inst = Instance.from_theta(_easy().theta, Shelf())
    with pytest.raises(ValueError, match="before_placement"):
        admm.solve(inst, "manual")
