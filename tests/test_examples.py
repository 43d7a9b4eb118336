import json

import pytest


def test_the_sb3_example_trains_saves_and_is_judged_by_verify(tmp_path):
    pytest.importorskip("stable_baselines3")
    import examples.sb3_ppo as example

    example.main(["--timesteps", "64", "--n-eval", "2", "--out", str(tmp_path)])
    assert (tmp_path / "ppo_bookplace.zip").exists()
    records = [json.loads(line) for line in (tmp_path / "eval" / "results.jsonl").read_text().splitlines()]
    assert {r["method"] for r in records} == {"constructive", "sb3_ppo"}
    assert all(r["solver_success"] for r in records if r["method"] == "sb3_ppo")


def test_the_plug_in_recipe_runs_and_counts_trials(tmp_path):
    import examples.plug_in_proposer as example

    example.main(["--n-test", "2", "--out", str(tmp_path), "--jobs", "2"])
    records = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    gaps = [r for r in records if r["method"] == "mpcc_gaps"]
    assert len(gaps) == 2
    assert all(1 <= r["trials"] <= 3 for r in gaps)
    proposer = example.GapProposer()
    theta = records[0]["theta"]
    cands = proposer.propose(theta, 3)
    assert 1 <= len(cands) <= 3 and all(c.shape == (4, 3) for c in cands)
