"""The fuzz suite (issue 16, item 6): every public entry point under hypothesis-drawn inputs.

Each target runs in its own worker process (``python -m tests.fuzz_targets TARGET N SEED``, see
``tests/fuzz_targets.py``), so an interpreter abort in pymunk's C library is a negative return
code here, naming the target, instead of a dead test run. Asserted per target: no abort, all N
cases run, no exception outside the target's documented types, every refusal's message naming its
field. The default run fuzzes a bounded number of cases; CI's slow stage 2000 cases per target:
the world (Θ, instance dicts, verify, the env, the generator, physics), the solver leaves, the
composition layer, the learners and both command lines (run in-process through their ``main``).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LIBRARY = (
    "from_theta", "from_dict", "verify", "env", "generator", "physics", "solvers", "policies", "learners"
)  # fmt: skip
CLIS = ("evaluate_cli", "train_cli")


def _fuzz(target: str, n: int, seed: int, timeout: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    out = subprocess.run(
        [sys.executable, "-m", "tests.fuzz_targets", target, str(n), str(seed)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )
    assert out.returncode >= 0, (
        f"the {target} fuzz worker was killed by signal {-out.returncode} (an interpreter abort):\n"
        f"{out.stderr[-3000:]}"
    )
    lines = out.stdout.strip().splitlines()
    assert lines, f"the {target} fuzz worker printed no counts (exit {out.returncode}):\n{out.stderr[-3000:]}"
    counts = json.loads(lines[-1])
    print(json.dumps({k: v for k, v in counts.items() if k != "failures"}))
    assert not counts["failures"], f"{target}: {len(counts['failures'])} failures, first:\n" + json.dumps(
        counts["failures"][0], indent=1
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert counts["cases"] == n, counts
    return counts


@pytest.mark.parametrize("target", LIBRARY)
def test_fuzz_library_bounded(target):
    _fuzz(target, 60, seed=0, timeout=180)


@pytest.mark.parametrize("target", CLIS)
def test_fuzz_cli_bounded(target):
    _fuzz(target, 10, seed=0, timeout=300)


@pytest.mark.slow
@pytest.mark.parametrize("target", LIBRARY + CLIS)
def test_fuzz_full(target):
    _fuzz(target, 2000, seed=1, timeout=2400)


@pytest.mark.xfail(
    strict=True, reason="gym.make calls render_mode.endswith before BookPlaceEnv can refuse it"
)
def test_known_gym_make_rejects_a_non_str_render_mode_with_a_value_or_type_error():
    import gymnasium as gym

    import bookshelf_env  # noqa: F401

    with pytest.raises((ValueError, TypeError)):
        gym.make("BookPlace-v0", render_mode=3)
