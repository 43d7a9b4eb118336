"""How far physics moves geometrically feasible solver placements: the basis of the motion tolerances.

    python benchmarks/tolerances.py --n 100

Solves seeded instances with the manual-guess MPCC, keeps the placements that pass the geometric
checks, and prints the sorted maximum centre displacement and rotation that the 1 s stability test
measures, plus how many would pass at several (px, rad) limits. A gap between "settles" and
"slides or tips" is what the defaults of ``Tolerances`` sit in.
"""

from __future__ import annotations

import argparse

import numpy as np
from tqdm import tqdm

from bookshelf_env import sample_instance, verify
from solvers.mpcc import MPCCSolver


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n", type=int, default=100)
    args = parser.parse_args()
    solver = MPCCSolver()
    moves, turns = [], []
    for seed in tqdm(range(args.n), desc="mpcc manual"):
        inst = sample_instance(np.random.default_rng(seed))
        result = solver.solve(inst, "manual")
        if result.placement is None:
            continue
        verdict = verify(inst, result.placement)
        if verdict.feasible:
            moves.append(verdict.stability.max_displacement)
            turns.append(verdict.stability.max_rotation)
    moves, turns = np.array(moves), np.array(turns)
    order = np.argsort(moves)
    print(f"{len(moves)} geometrically feasible placements of {args.n} instances")
    print("max displacement [px], sorted:", np.round(moves[order], 2).tolist())
    print("its rotation [rad]:          ", np.round(turns[order], 3).tolist())
    print("| limit (px, rad) | pass |\n|---|---|")
    for d, r in [(2.0, 0.05), (3.0, 0.1), (4.0, 0.1), (5.0, 0.15)]:
        print(f"| {d}, {r} | {np.mean((moves <= d) & (turns <= r)):.1%} |")


if __name__ == "__main__":
    main()
