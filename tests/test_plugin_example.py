"""examples/plug_in_proposer.py runs as its docstring says: the command line it shows, from the
repository root, with nothing on PYTHONPATH (as a user runs it), at a smoke budget; its records'
success is the verifier's, checked again here."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import examples.plug_in_proposer as example
from bookshelf_env import Instance, verify

ROOT = Path(__file__).resolve().parent.parent


def docstring_command() -> list[str]:
    """The command line the example's docstring shows."""
    lines = [line.strip() for line in (example.__doc__ or "").splitlines()]
    shown = [line for line in lines if line.startswith("python ")]
    assert len(shown) == 1, f"the docstring should show one command line, got {shown}"
    return shlex.split(shown[0])


def with_flag(argv: list[str], flag: str, value: str) -> list[str]:
    assert flag in argv, f"the docstring's command has no {flag}"
    i = argv.index(flag)
    return [*argv[: i + 1], value, *argv[i + 2 :]]


def test_the_plug_in_example_runs_as_its_docstring_says(tmp_path: Path) -> None:
    argv = docstring_command()
    assert argv[0] == "python" and "--jobs" in argv
    argv = with_flag(with_flag(argv, "--n-test", "2"), "--out", str(tmp_path / "plugin"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy")
    proc = subprocess.run(
        [sys.executable, *argv[1:]], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, f"`{' '.join(argv)}` failed:\n{proc.stderr[-4000:]}"
    assert "mpcc_gaps" in proc.stdout  # the summary table
    records = [json.loads(line) for line in (tmp_path / "plugin" / "results.jsonl").read_text().splitlines()]
    gaps = [r for r in records if r["method"] == "mpcc_gaps"]
    assert len(gaps) == 2 and all(1 <= r["trials"] <= 3 for r in gaps)
    for r in records:  # success is the verifier's verdict: judge every placement again
        inst = Instance.from_dict(r["instance"])
        judged = r["placement"] is not None and verify(inst, r["placement"]).success
        assert judged == r["verified_success"], (r["method"], r["seed"])
    assert any(r["verified_success"] for r in gaps), "no gap-guess MPCC placement verified"
