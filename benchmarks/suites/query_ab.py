"""One policy in two checkouts, query by query: the same test instances answered in turn by each.

Each side is a worker process (``benchmarks/query_worker.py``) importing one checkout's packages;
the driver sends test instance i to one, then to the other (which goes first alternates), so a
busy machine slows both alike and the ratios hold. A side's query time is its policy's wall clock
(``SolveResult.wall_time``, as evaluate.py records it: proposal, every solve, every verify that
chooses between candidates); the verdict is that checkout's ``verify`` of the answer. The rows:
median, p90 and p99 of each side, their ratios (new / old), how many verdicts differ, the largest
placement difference (px and rad), and where a query's time goes on each side (``time_split``:
the proposer, the solvers' Python around their backends, the backends, the verifies), the
profile table of issue 29.

    git worktree add /tmp/old <commit>    # the code to compare against
    python benchmarks/run.py query_ab --old /tmp/old --method knn_exact --size 1000 --n-test 400
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from harness import ROOT, Row, spread, suite

WORKER = Path(__file__).resolve().parents[1] / "query_worker.py"


@dataclass(frozen=True)
class Args:
    old: Path = field(default=Path("/tmp/old"), metadata={"help": "the checkout to compare against"})
    new: Path = field(default=ROOT, metadata={"help": "the checkout measured (default: this one)"})
    method: str = field(default="knn_exact", metadata={"help": "a registered policy"})
    size: int = field(default=1000, metadata={"help": "training rows (0: a method without data)"})
    n_test: int = field(default=400, metadata={"help": "test instances (seeds TEST_SEED_OFFSET + i)"})
    data_dir: Path = field(default=Path("runs/data"), metadata={"help": "evaluate.py's data directory"})

    def __post_init__(self) -> None:
        for side in ("old", "new"):
            if not (Path(getattr(self, side)) / "bookplace" / "__init__.py").is_file():
                raise ValueError(
                    f"query_ab --{side} must be a checkout holding bookplace/, got {getattr(self, side)}"
                )
        if self.n_test < 1 or self.size < 0:
            raise ValueError(f"query_ab needs n_test >= 1 and size >= 0, got {self.n_test}, {self.size}")


class _Side:
    """A worker process answering queries, one JSON line each."""

    def __init__(self, root: Path, args: Args) -> None:
        argv = [sys.executable, str(WORKER), str(root), args.method, str(args.size), str(args.data_dir)]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
        self.proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        line = self.proc.stdout.readline()
        if line.strip() != "ready":
            self.proc.kill()
            raise RuntimeError(f"the worker of {root} did not start (printed {line!r})")

    def ask(self, i: int) -> dict[str, Any]:
        self.proc.stdin.write(f"{i}\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def _difference(a: list | None, b: list | None) -> tuple[float, float]:
    if a is None or b is None:
        return (0.0, 0.0) if a is b else (np.inf, np.inf)
    d = np.abs(np.asarray(a) - np.asarray(b))
    return float(d[:, :2].max()), float(d[:, 2].max())


def _profile(answers: list[dict[str, Any]]) -> dict[str, float]:
    """Mean ms per query in each part: the proposer, the solvers' Python around their backends,
    the backends (PIQP, IPOPT, ...), the verifies choosing between candidates, and the rest."""
    parts = ("proposal", "solve", "backend", "verify")
    mean = {k: float(np.mean([a["split_ms"].get(k, 0.0) for a in answers])) for k in parts}
    wall = float(np.mean([a["wall_ms"] for a in answers]))
    return {
        "proposal": mean["proposal"],
        "solver_python": mean["solve"] - mean["backend"],
        "backend": mean["backend"],
        "verify": mean["verify"],
        "other": wall - mean["proposal"] - mean["solve"] - mean["verify"],
    }


@suite("query_ab", Args)
def run(args: Args) -> list[Row]:
    """Per side: time per query and its split; between sides: ratios, verdict and placement agreement."""
    sides = {"old": _Side(args.old, args), "new": _Side(args.new, args)}  # one at a time: a shared cache
    answers: dict[str, list[dict[str, Any]]] = {"old": [], "new": []}
    try:
        for i in range(args.n_test):
            for name in ("old", "new") if i % 2 == 0 else ("new", "old"):
                answers[name].append(sides[name].ask(i))
    finally:
        for side in sides.values():
            side.close()
    q = {"method": args.method, "data": args.size}
    rows: list[Row] = []
    for name, got in answers.items():
        p = {**q, "code": name}
        rows += spread([a["wall_ms"] for a in got], "ms", **p, over="every query")
        rows.append(Row("verified", sum(a["success"] for a in got), "of n_test", p))
        rows.append(Row("fallback", sum(a["fallback"] for a in got), "of n_test", p))
        rows.append(Row("trials_mean", float(np.mean([a["trials"] for a in got])), "", p))
        wall = float(np.mean([a["wall_ms"] for a in got]))
        for part, ms in _profile(got).items():
            rows.append(Row("mean_ms", ms, "ms", {**p, "part": part}))
            rows.append(Row("share", ms / wall, "of the mean query", {**p, "part": part}))
    old, new = answers["old"], answers["new"]
    for stat in ("median", "p99"):
        f = np.median if stat == "median" else (lambda v: np.percentile(v, 99))
        ratio = f([a["wall_ms"] for a in new]) / f([a["wall_ms"] for a in old])
        rows.append(Row(f"ratio_{stat}", float(ratio), "new / old", q))
    rows.append(
        Row(
            "verdicts_differ", sum(a["success"] != b["success"] for a, b in zip(old, new, strict=True)), "", q
        )
    )
    diffs = [_difference(a["placement"], b["placement"]) for a, b in zip(old, new, strict=True)]
    rows.append(Row("placement_max_diff", max(d[0] for d in diffs), "px", q))
    rows.append(Row("placement_max_diff_angle", max(d[1] for d in diffs), "rad", q))
    return rows
