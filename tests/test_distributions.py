"""Named test distributions (issue 32): presets that are reproducible, differ from the paper's where
they say, are refused clearly when unknown or infeasible, and a sweep over several of them."""

import json

import numpy as np
import pytest

from bookplace.commands import evaluate
from bookplace.evaluation import EvalConfig
from bookplace.evaluation.identity import identity_inputs
from bookplace.evaluation.tables import summarise
from bookplace.policies.registry import policy_spec
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, Instance, Shelf, sample_instance
from bookshelf_env.distributions import DISTRIBUTIONS, TestDistribution, test_distribution


def _draw(name: str, n_books: int, seed: int) -> Instance:
    return sample_instance(
        np.random.default_rng(TEST_SEED_OFFSET + seed), test_distribution(name).config(n_books)
    )


@pytest.mark.parametrize("n_books", [2, 5])
@pytest.mark.parametrize("name", sorted(DISTRIBUTIONS))
def test_every_preset_draws_the_same_instance_from_the_same_seed(name, n_books):
    first, again = _draw(name, n_books, 3), _draw(name, n_books, 3)
    assert first == again
    assert len(first.stored) == n_books
    assert first.shelf == test_distribution(name).config(n_books).resolved_shelf


def test_the_paper_preset_is_the_generator_the_test_sets_always_used():
    for seed in range(3):
        plain = sample_instance(np.random.default_rng(TEST_SEED_OFFSET + seed), GeneratorConfig(n_books=3))
        assert _draw("paper", 3, seed) == plain


def test_the_shifts_change_what_they_say():
    wide = [_draw("wide", 3, s) for s in range(5)]
    widths = np.concatenate([inst.sizes[:, 0] for inst in wide])
    assert widths.min() >= 30 and widths.max() <= 50
    assert wide[0].shelf == Shelf(216.0, 110.0)
    tall = np.concatenate([_draw("tall", 3, s).sizes[:, 1] for s in range(5)])
    assert tall.min() >= 80 and tall.max() <= 100
    assert _draw("narrow", 3, 0).shelf == Shelf(164.0, 110.0)
    assert test_distribution("tilted").config(3).straight_accept_probability == 0.0
    assert _draw("wide", 3, 0) != _draw("paper", 3, 0)


def test_an_unknown_or_infeasible_distribution_is_one_clear_error(tmp_path):
    with pytest.raises(ValueError, match=r"unknown test distribution 'roomy'.*'narrow'"):
        test_distribution("roomy")
    cramped = TestDistribution("cramped", 1, "wide books, the paper's shelf", lambda n: {
        "width_range": (30, 50), "shelf": Shelf(176.0, 110.0)})  # fmt: skip
    with pytest.raises(ValueError, match=r"cramped@v1 cannot be drawn at N = 3: .*cannot hold 4 upright"):
        cramped.config(3)
    with pytest.raises(ValueError, match="--test-distribution: unknown test distribution 'roomy'"):
        EvalConfig(test_distribution=("roomy",), out=tmp_path)
    with pytest.raises(ValueError, match="distinct"):
        EvalConfig(test_distribution=("wide", "wide"), out=tmp_path)
    with pytest.raises(ValueError, match="--theta-file gives the instances itself"):
        EvalConfig(test_distribution=("wide",), theta_file=tmp_path / "t.npy", out=tmp_path)


def test_evaluate_refuses_an_unknown_distribution_with_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        evaluate.main(["--methods", "constructive", "--test-distribution", "roomy", "--out", str(tmp_path)])
    assert exit_.value.code == 2
    assert "unknown test distribution 'roomy'" in capsys.readouterr().err


def test_the_distribution_is_part_of_the_identity_and_the_paper_one_is_unchanged(tmp_path):
    spec = policy_spec("constructive")
    paper = identity_inputs(EvalConfig(out=tmp_path), spec)
    wide = identity_inputs(EvalConfig(out=tmp_path, test_distribution=("wide",)), spec)
    assert paper["instances"] == "seeds"  # records made before distributions had names still match
    assert wide["instances"] == "seeds:wide@v1"


def test_a_sweep_over_several_distributions_writes_each_and_the_shift_table(tmp_path, capsys):
    out = tmp_path / "eval"
    argv = ["--methods", "constructive", "--n-test", "3", "--pictures", "0", "--out", str(out)]
    evaluate.main([*argv, "--test-distribution", "paper", "narrow"])
    for name in ("paper", "narrow"):
        records = [json.loads(line) for line in (out / name / "results.jsonl").read_text().splitlines()]
        assert len(records) == 3 and {r["distribution"] for r in records} == {f"{name}@v1"}
        for r in records:  # each record's instance is the distribution's draw at its seed
            assert Instance.from_dict(r["instance"]) == _draw(name, 3, r["seed"] - TEST_SEED_OFFSET)
    for name in ("shift.md", "shift.csv", "shift.png", "shift.pdf"):
        assert (out / name).is_file(), name
    table = (out / "shift.md").read_text()
    assert "| constructive |" in table and "narrow" in table
    assert "Test distribution: `narrow@v1`" in (out / "narrow" / "summary.md").read_text()


def test_the_papers_figures_stand_beside_its_own_distribution_only():
    rec = {"method": "mpcc_manual", "data_size": 0, "seed": 1, "verified_success": True,
           "solver_success": True, "solve_time_s": 0.1, "objective": -1.0, "cost": 1.0, "trials": 1,
           "n_books": 3}  # fmt: skip
    assert summarise([{**rec, "distribution": "paper@v1"}])[0]["paper_success"] != ""
    assert summarise([{**rec, "distribution": "wide@v1"}])[0]["paper_success"] == ""
