import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _docstring_command(script: str, marker: str) -> list[str]:
    """The command line of ``script``'s docstring that ends in ``# <marker>`` (continuations joined)."""
    import ast

    doc = ast.get_docstring(ast.parse((ROOT / script).read_text()))
    text = doc.replace("\\\n", " ")
    for line in text.splitlines():
        if line.strip().startswith("python ") and line.rstrip().endswith(f"# {marker}"):
            return shlex.split(line.split("#")[0])
    raise AssertionError(f"{script}'s docstring has no command marked '# {marker}'")


def _run_as_documented(command: list[str], out: Path) -> subprocess.CompletedProcess:
    """Run a docstring command from the repository root, its --out redirected to ``out``."""
    args = list(command)
    args[args.index("--out") + 1] = str(out)
    assert args[0] == "python"
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    done = subprocess.run(
        [sys.executable, *args[1:]], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def _agent(out: Path) -> dict:
    return json.loads((out / "results.json").read_text())["agent"]


def test_the_sb3_ppo_smoke_run_as_documented_trains_a_verified_residual_agent(tmp_path):
    pytest.importorskip("stable_baselines3")
    done = _run_as_documented(_docstring_command("examples/sb3_ppo.py", "a smoke run"), tmp_path)
    assert (tmp_path / "ppo_bookplace.zip").exists() and (tmp_path / "learning_curve.png").exists()
    results = json.loads((tmp_path / "results.json").read_text())
    agent = results["agent"]
    assert agent["n"] == 5 and len(results["per_episode"]["agent"]) == 5
    # the residual agent starts at the constructive placement: it verifies (by verify) at once
    assert agent["successes"] >= 0.9 * agent["n"], agent
    assert results["constructive placement"]["successes"] == 5
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["hyperparams"]["env_kwargs"]["action_mode"] == "residual"
    assert re.fullmatch(r"[0-9a-f]{40}", config["provenance"]["git_commit"])
    assert "| PPO, " in done.stdout and "success by verify" in done.stdout
    rows = (tmp_path / "curve.csv").read_text().splitlines()
    assert rows[0].startswith("steps,") and len(rows) >= 3  # header, before training, after


@pytest.mark.slow
def test_the_sb3_sac_smoke_run_as_documented_trains_a_verified_residual_agent(tmp_path):
    pytest.importorskip("stable_baselines3")
    _run_as_documented(_docstring_command("examples/sb3_ppo.py", "a SAC smoke run"), tmp_path)
    assert (tmp_path / "sac_bookplace.zip").exists()
    agent = _agent(tmp_path)
    assert agent["successes"] >= 0.9 * agent["n"], agent


def test_the_sb3_example_names_what_a_data_driven_base_policy_lacks():
    pytest.importorskip("stable_baselines3")
    import examples.sb3_ppo as example

    with pytest.raises(SystemExit, match="base policy 'knn_exact' is data-driven and was given no data"):
        example.run(example.parse_args(["--base-policy", "knn_exact", "--out", "unused"]))
    with pytest.raises(SystemExit, match="--base-policy needs --action-mode residual or --reward-mode"):
        example.run(example.parse_args(["--base-policy", "mpcc_zero", "--action-mode", "absolute",
                                        "--reward-mode", "sparse", "--out", "unused"]))  # fmt: skip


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
