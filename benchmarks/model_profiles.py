"""The paper's rows against the physical rows, side by side on the same instances (issue 14).

Reads two evaluate.py runs that differ only in ``--model`` and prints, per method and data size,
the solver's claim, verify's verdict, the gap between them, and the time per query; then the
claimed-but-rejected placements of each run by what `verify` saw first.

    python evaluate.py --methods mpcc_manual mpcc_constructive admm knn_mpcc --sizes 100 1000 \\
        --n-test 400 --jobs 2 --model paper --out runs/physics_paper
    python evaluate.py ... --model physical --out runs/physics_physical
    python benchmarks/model_profiles.py runs/physics_paper runs/physics_physical
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from pathlib import Path

import numpy as np


def load(out: Path) -> dict[tuple[str, int], dict[int, dict]]:
    """Records of a run by (method, data size), then by seed (the last record of a seed wins)."""
    runs: dict[tuple[str, int], dict[int, dict]] = {}
    with open(out / "results.jsonl") as f:
        for line in f:
            if line.strip():
                r = json.loads(line)
                runs.setdefault((r["method"], r["data_size"]), {})[r["seed"]] = r
    return runs


def row(recs: list[dict]) -> tuple[float, float, float, float, float]:
    """(claimed %, claimed by any candidate %, verified %, median ms, mean ms) of a list of records."""
    claimed = 100 * np.mean([r["solver_success"] for r in recs])
    anyc = 100 * np.mean([r.get("any_candidate_claimed", r["solver_success"]) for r in recs])
    verified = 100 * np.mean([r["verified_success"] for r in recs])
    times = np.array([r["solve_time_s"] for r in recs]) * 1e3
    return claimed, anyc, verified, float(np.median(times)), float(np.mean(times))


def first_violation(r: dict) -> str:
    return r["violations"][0].split("[")[0] if r["violations"] else "none"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paper", type=Path, help="evaluate.py --out of the --model paper run")
    ap.add_argument("physical", type=Path, help="evaluate.py --out of the --model physical run")
    a = ap.parse_args()
    paper, physical = load(a.paper), load(a.physical)
    print(
        "| method | data | n | paper: claimed | verified | gap | median / mean ms "
        "| physical: claimed | verified | gap | median / mean ms | verified Δ |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for key in sorted(set(paper) & set(physical), key=lambda k: (k[0], k[1])):
        seeds = sorted(set(paper[key]) & set(physical[key]))
        p = row([paper[key][s] for s in seeds])
        q = row([physical[key][s] for s in seeds])
        print(
            f"| {key[0]} | {key[1]} | {len(seeds)} | {p[0]:.2f}% | {p[2]:.2f}% | {p[0] - p[2]:.2f} "
            f"| {p[3]:.0f} / {p[4]:.0f} | {q[0]:.2f}% | {q[2]:.2f}% | {q[0] - q[2]:.2f} "
            f"| {q[3]:.0f} / {q[4]:.0f} | {q[2] - p[2]:+.2f} |"
        )
    print("\nClaimed but rejected by verify, by the first violation:\n")
    for name, runs in (("paper", paper), ("physical", physical)):
        counts = Counter(
            (key[0], key[1], first_violation(r))
            for key, recs in runs.items()
            for r in recs.values()
            if r["solver_success"] and not r["verified_success"]
        )
        print(f"- {name}: " + ", ".join(f"{m}@{d} {v} {n}" for (m, d, v), n in sorted(counts.items())))


if __name__ == "__main__":
    main()
