import json

import pytest


def test_the_sb3_example_trains_saves_and_is_judged_by_verify(tmp_path):
    pytest.importorskip("stable_baselines3")
    import examples.sb3_ppo as example

    example.main(["--timesteps", "64", "--n-eval", "2", "--out", str(tmp_path)])
    assert (tmp_path / "ppo_bookplace.zip").exists()
    records = [json.loads(line) for line in (tmp_path / "eval" / "results.jsonl").read_text().splitlines()]
    assert {r["method"] for r in records} == {"constructive", "sb3"}
    assert all(r["solver_success"] for r in records if r["method"] == "sb3")
