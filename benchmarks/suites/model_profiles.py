"""The paper's rows against the physical rows on the same instances, from two evaluate.py runs (issue 14).

Reads two ``evaluate.py --out`` folders that differ only in ``--model`` and records, per method
and data size (on the seeds both hold): the solver's claim (the returned candidate's, and any
candidate's), verify's verdict, the gap between them, median and mean ms per query under each
model, the change in verified success, and the claimed-but-rejected records of each run by the
first violation ``verify`` saw.

    python evaluate.py --methods mpcc_manual mpcc_constructive admm knn_mpcc --sizes 100 1000 \\
        --n-test 400 --jobs 2 --model paper --out runs/physics/paper
    python evaluate.py ... --model physical --out runs/physics/physical
    python benchmarks/run.py model_profiles --paper runs/physics/paper --physical runs/physics/physical
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite


@dataclass(frozen=True)
class Args:
    paper: Path = field(default=Path("runs/physics/paper"), metadata={"help": "the --model paper run"})
    physical: Path = field(
        default=Path("runs/physics/physical"), metadata={"help": "the --model physical run"}
    )


def load_run(out: Path) -> dict[tuple[str, int], dict[int, dict]]:
    """Records of a run by (method, data size), then by seed (the last record of a seed wins)."""
    path = out / "results.jsonl"
    if not path.exists():
        raise SystemExit(f"model_profiles: {path} does not exist (an evaluate.py --out folder is expected)")
    runs: dict[tuple[str, int], dict[int, dict]] = {}
    for line in path.read_text().splitlines():
        if line.strip():
            r = json.loads(line)
            runs.setdefault((r["method"], r["data_size"]), {})[r["seed"]] = r
    return runs


def _rows(recs: list[dict], p: dict) -> list[Row]:
    n = len(recs)
    times = np.array([r["solve_time_s"] for r in recs]) * 1e3
    claimed = sum(bool(r["solver_success"]) for r in recs)
    verified = sum(bool(r["verified_success"]) for r in recs)
    return [
        share("claimed", claimed, n, **p),
        share(
            "claimed_any_candidate",
            sum(bool(r.get("any_candidate_claimed", r["solver_success"])) for r in recs),
            n,
            **p,
        ),
        share("verified", verified, n, **p),
        Row("claim_gap", 100 * (claimed - verified) / n, "points", p),
        Row("median", float(np.median(times)), "ms", p),
        Row("mean", float(np.mean(times)), "ms", p),
    ]


@suite("model_profiles", Args)
def run(args: Args) -> list[Row]:
    """Per method, data size and model: claimed, verified, their gap and times; rejections by kind."""
    runs = {"paper": load_run(args.paper), "physical": load_run(args.physical)}
    rows: list[Row] = []
    for key in sorted(set(runs["paper"]) & set(runs["physical"])):
        seeds = sorted(set(runs["paper"][key]) & set(runs["physical"][key]))
        verified = {}
        for model, recs in runs.items():
            chosen = [recs[key][s] for s in seeds]
            rows += _rows(chosen, {"method": key[0], "data": key[1], "model": model})
            verified[model] = sum(bool(r["verified_success"]) for r in chosen)
        delta = 100 * (verified["physical"] - verified["paper"]) / len(seeds)
        rows.append(
            Row(
                "verified_delta",
                delta,
                "points",
                {"method": key[0], "data": key[1], "what": "physical − paper"},
            )
        )
    for model, recs in runs.items():
        counts = Counter(
            (key[0], key[1], r["violations"][0].split("[")[0] if r["violations"] else "none")
            for key, by_seed in recs.items()
            for r in by_seed.values()
            if r["solver_success"] and not r["verified_success"]
        )
        rows += [
            Row("claimed_rejected", c, "", {"model": model, "method": m, "data": d, "first_violation": v})
            for (m, d, v), c in sorted(counts.items())
        ]
    return rows
