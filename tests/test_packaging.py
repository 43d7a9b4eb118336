"""What ``pip install .`` puts on the path: exactly the import names bookplace, bookshelf_env,
solvers and learners (the package index has other distributions called solvers, learners and
policies, so the distribution adds no generic name beyond the design card's), and the two commands."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_wheel_installs_exactly_the_four_import_names_and_the_commands(tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(ROOT),
        ],
        check=True,
        cwd=tmp_path,
    )
    names = {
        p.name
        for p in target.iterdir()
        if not p.name.endswith((".dist-info", ".egg-info")) and p.name != "bin"
    }
    assert names == {"bookplace", "bookshelf_env", "solvers", "learners"}
    assert not (target / "policies").exists()
    assert (target / "bookplace" / "evaluation" / "data" / "best_known_n3.json").exists()  # package data
    assert {"bookplace-evaluate", "bookplace-train"} <= {p.name for p in (target / "bin").iterdir()}
    probe = (
        "import importlib.util as u; print(u.find_spec('policies') is None, u.find_spec('bookplace').origin)"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=tmp_path,
        env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"},
    ).stdout.split()  # fmt: skip
    assert out[0] == "True" and out[1].startswith(str(target))
