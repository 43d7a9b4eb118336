"""Direct physics calls with degenerate, non-finite, huge and negative sizes and poses (issue 28): the
simulator refuses every bad input with a ValueError before chipmunk sees it (a zero moment of inertia
aborts the interpreter there), and simulates every good one. The cases run in a child process, so an
abort is counted, not fatal to the test run."""

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOOD_SIZES = [[20.0, 60.0], [30.0, 80.0], [15.0, 50.0]]
GOOD_POSES = [[-50.0, 30.0, 0.0], [0.0, 40.0, 0.0], [50.0, 25.0, 0.0]]
BAD_LENGTHS = [
    0.0,
    -0.0,
    1.0,
    2.0,
    9.99,
    -20.0,
    1000.5,
    1e5,
    1e308,
    float("nan"),
    float("inf"),
    float("-inf"),
]
GOOD_LENGTHS = [10.0, 11.5, 40.0, 90.0, 999.0]
BAD_COORDS = [float("nan"), float("inf"), float("-inf"), 1e300, -1e5, 10_000.5]
GOOD_COORDS = [-9_999.0, -80.0, 0.0, 55.5, 9_999.0]
BAD_ANGLES = [float("nan"), float("inf"), float("-inf")]
GOOD_ANGLES = [-1e16, -99.0, -np.pi / 2, 0.0, 0.3, np.pi, 1e3]  # beyond ±π: modulo a full turn


def _cases() -> list[dict]:
    cases = []
    for book, side in itertools.product(range(3), range(2)):
        for value in BAD_LENGTHS + GOOD_LENGTHS:
            sizes = [list(s) for s in GOOD_SIZES]
            sizes[book][side] = value
            cases.append({"sizes": sizes, "poses": GOOD_POSES, "bad": value not in GOOD_LENGTHS})
    for book, k in itertools.product(range(3), range(3)):
        for value in (BAD_ANGLES + GOOD_ANGLES) if k == 2 else (BAD_COORDS + GOOD_COORDS):
            poses = [list(p) for p in GOOD_POSES]
            poses[book][k] = value
            good = GOOD_ANGLES if k == 2 else GOOD_COORDS
            cases.append({"sizes": GOOD_SIZES, "poses": poses, "bad": value not in good})
    for n in range(1, 9):  # fine shapes of every N
        poses = [[-80.0 + 20 * i, 30.0, 0.0] for i in range(n)]
        cases.append({"sizes": [[20.0, 60.0]] * n, "poses": poses, "bad": False})
    for sizes, poses in (
        ([], []), ([[20.0, 60.0]], []), ([[20.0, 60.0]] * 2, [[0.0, 30.0, 0.0]]),
        ([20.0, 60.0], [0.0, 30.0, 0.0]), ([[20.0, 60.0, 1.0]], [[0.0, 30.0, 0.0]]),
        ([[20.0, 60.0]], [[0.0, 30.0]]), ([["a", 60.0]], [[0.0, 30.0, 0.0]]),
        ([[None, 60.0]], [[0.0, 30.0, 0.0]]), ([[[20.0], [60.0]]], [[0.0, 30.0, 0.0]]), ("x", "y"),
    ):  # fmt: skip
        cases.append({"sizes": sizes, "poses": poses, "bad": True})
    for shelf in ("none", "str", "tiny"):
        cases.append({"sizes": GOOD_SIZES, "poses": GOOD_POSES, "bad": True, "shelf": shelf})
    for entry in ("world", "settle"):
        cases += [{**c, "entry": entry} for c in cases[::2]]
    return cases


CHILD = r"""
import json, sys
import numpy as np
from bookshelf_env import Shelf
from bookshelf_env.physics import ShelfWorld, settle, stability_report
for line in sys.stdin:
    case = json.loads(line)
    try:
        shelf = {"none": None, "str": "shelf"}.get(case.get("shelf"), Shelf())
        if case.get("shelf") == "tiny":
            shelf = Shelf(5.0, 5.0)
        if case.get("entry") == "world":
            ShelfWorld(shelf, case["sizes"], case["poses"])
        elif case.get("entry") == "settle":
            settle(ShelfWorld(shelf, case["sizes"], case["poses"]), max_time=0.2)
        else:
            report = stability_report(shelf, case["sizes"], case["poses"], duration=0.2)
            assert np.all(np.isfinite(report.displacement))
        outcome = "ran"
    except ValueError:
        outcome = "refused"
    except Exception as e:  # anything else is a finding: not a clear error
        outcome = f"{type(e).__name__}: {e}"
    print(outcome, flush=True)
"""


def test_no_bad_physics_input_aborts_or_is_simulated_and_every_good_one_runs(tmp_path):
    cases = _cases()
    assert len(cases) >= 400, len(cases)
    outcomes: list[str] = []
    while len(outcomes) < len(cases):  # a child that aborts is restarted after the case it died on
        todo = cases[len(outcomes) :]
        child = subprocess.run(
            [sys.executable, "-c", CHILD], input="".join(json.dumps(c) + "\n" for c in todo),
            capture_output=True, text=True, cwd=ROOT, timeout=600,
        )  # fmt: skip
        got = child.stdout.splitlines()
        outcomes += got
        if child.returncode != 0 and len(outcomes) < len(cases):
            outcomes.append(f"abort (rc {child.returncode})")
    aborts = [c for c, o in zip(cases, outcomes, strict=True) if o.startswith("abort")]
    silent = [c for c, o in zip(cases, outcomes, strict=True) if c["bad"] and o == "ran"]
    unclear = [(c, o) for c, o in zip(cases, outcomes, strict=True) if o not in ("ran", "refused")]
    refused_good = [c for c, o in zip(cases, outcomes, strict=True) if not c["bad"] and o != "ran"]
    assert not aborts and not silent and not unclear and not refused_good, (
        aborts[:3],
        silent[:3],
        unclear[:3],
        refused_good[:3],
    )
