"""The paper's rows run the paper's loops (issue 26): a paper row stops at the first candidate its
solver claims, our ``*_verified`` variant at the first one ``verify`` accepts; records say which
rule ran; a changed solver default is a new run identity, recomputed with a message."""

import json

import numpy as np
import pytest

import bookplace.evaluation as evaluation
from bookplace import make_policy
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, verify
from solvers.constructive import constructive_placement
from solvers.result import SolveResult


class ScriptedProposer:
    """Two candidates, by name."""

    def propose(self, theta, k):
        return ["claimed_but_rejected", "claimed_and_verified"][:k]


class ScriptedSolver:
    """Claims success on both candidates: the first placement overlaps (verify rejects it), the
    second is the constructive placement (verify accepts it)."""

    def __init__(self, instance):
        self.good = constructive_placement(instance)
        self.bad = self.good.copy()
        self.bad[-1, :2] = self.good[0, :2]  # the book in hand on top of stored book 0

    def solve(self, instance, guess, trial=1):
        placement = self.bad if guess == "claimed_but_rejected" else self.good
        return SolveResult(True, placement.copy(), -1.0, "solved", trials=trial)


@pytest.fixture(scope="module")
def instance():
    return sample_instance(np.random.default_rng(TEST_SEED_OFFSET), GeneratorConfig())


@pytest.mark.parametrize(
    "paper, ours",
    [
        ("knn_mpcc", "knn_mpcc_verified"),
        ("knn_miqp", "knn_miqp_verified"),
        ("coco_miqp", "coco_miqp_verified"),
    ],
)
def test_a_paper_row_returns_the_first_claimed_candidate_and_our_variant_the_first_verified(
    instance, paper, ours
):
    script = ScriptedSolver(instance)
    assert not verify(instance, script.bad).success and verify(instance, script.good).success
    answers = {}
    for name in (paper, ours):
        policy = make_policy(name, learner=ScriptedProposer())
        policy.solver = script  # the row's own candidate loop, with a scripted solver leaf
        answers[name] = policy.solve(instance)
    assert answers[paper].trials == 1 and answers[paper].extras["stop_on"] == "solver"
    np.testing.assert_array_equal(answers[paper].placement, script.bad)
    assert answers[ours].trials == 2 and answers[ours].extras["stop_on"] == "verify"
    np.testing.assert_array_equal(answers[ours].placement, script.good)


def test_records_carry_the_stop_rule_and_the_iterations(tmp_path):
    records = evaluation.run(evaluation.EvalConfig(methods=("mpcc_manual", "admm"), n_test=1, out=tmp_path))
    by = {r["method"]: r for r in records}
    assert by["mpcc_manual"]["stop_on"] == "solver" and by["admm"]["stop_on"] == "solver"
    assert isinstance(by["mpcc_manual"]["iterations"], int) and by["mpcc_manual"]["iterations"] > 0
    assert by["admm"]["iterations"] >= 1


def test_a_changed_solver_default_is_recomputed_with_a_message_naming_it(tmp_path, monkeypatch, capsys):
    from solvers.mpcc import MPCCSettings

    config = evaluation.EvalConfig(methods=("mpcc_manual",), n_test=2, out=tmp_path)
    first = evaluation.run(config)
    again = evaluation.run(config)  # same settings: every record reused
    assert [r["identity"] for r in again] == [r["identity"] for r in first]
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 2
    capsys.readouterr()
    defaults = list(MPCCSettings.__init__.__defaults__)
    defaults[3] = 1e-7  # complementarity_eps, a solver default that changes answers
    monkeypatch.setattr(MPCCSettings.__init__, "__defaults__", tuple(defaults))
    assert MPCCSettings().complementarity_eps == 1e-7
    changed = evaluation.run(config)
    said = capsys.readouterr().out
    assert "2 stored records of mpcc_manual were made under other settings" in said
    assert "complementarity_eps" in said
    assert {r["identity"] for r in changed}.isdisjoint({r["identity"] for r in first})
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == 4  # kept, not mixed
    identities = json.loads((tmp_path / "identities.json").read_text())
    assert {first[0]["identity"], changed[0]["identity"]} <= set(identities)


def test_an_edited_theta_file_is_recomputed_not_reused(tmp_path, capsys):
    rows = [
        sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i), GeneratorConfig()).theta.copy()
        for i in (0, 1)
    ]
    theta = tmp_path / "theta.json"
    theta.write_text(json.dumps([r.tolist() for r in rows]))
    config = evaluation.EvalConfig(
        methods=("constructive",), n_test=2, theta_file=theta, out=tmp_path / "out"
    )
    first = evaluation.run(config)
    capsys.readouterr()
    rows[1][0] += 1.0  # in the second row, stored book 0 moved by 1 px: another instance
    theta.write_text(json.dumps([r.tolist() for r in rows]))
    again = evaluation.run(config)
    assert "changed: instances" in capsys.readouterr().out
    assert {r["identity"] for r in again}.isdisjoint({r["identity"] for r in first})
    assert [r["theta"] for r in again] == [r.tolist() for r in rows]


def test_relabelled_training_rows_are_recomputed_and_their_learner_refitted(tmp_path, capsys):
    from bookplace.collect import GenerationConfig, generate
    from learners.base import file_sha256
    from learners.dataset import load

    data_dir = tmp_path / "data"
    generate(GenerationConfig(n=6, shard_size=3, jobs=1, progress=False), data_dir / "n3_mpcc")
    config = evaluation.EvalConfig(
        methods=("knn_exact",), sizes=(1,), n_test=1, data_dir=data_dir, out=tmp_path / "o"
    )
    first = evaluation.run(config)
    again = evaluation.run(config)
    assert [r["identity"] for r in again] == [r["identity"] for r in first]  # same rows: reused
    capsys.readouterr()
    shard = sorted((data_dir / "n3_mpcc").glob("shard_*.npz"))[0]  # holds the first solved row
    columns = dict(np.load(shard))
    columns["x"] = columns["x"] + 1e-3  # relabelled: other solutions, a sidecar of their own
    with open(shard, "wb") as f:
        np.savez(f, **columns)
    side = shard.with_name(shard.name + ".json")
    side.write_text(json.dumps({**json.loads(side.read_text()), "sha256": file_sha256(shard)}))
    assert len(load(data_dir / "n3_mpcc").solved(1).theta) == 1  # still a valid dataset
    changed = evaluation.run(config)
    assert "changed: training_rows" in capsys.readouterr().out
    assert {r["identity"] for r in changed}.isdisjoint({r["identity"] for r in first})
