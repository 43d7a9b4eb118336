"""How far physics moves geometrically feasible solver placements: the basis of the motion tolerances.

Solves seeded instances (seeds 0..n-1) with the manual-guess MPCC, keeps the placements that
pass the geometric checks, and records each one's largest centre displacement and rotation in the
1 s stability test, the share that passes at several (px, rad) limits, and the widest gap in the
sorted displacements: what the defaults of ``Tolerances`` (3 px, 0.1 rad) sit in, between
"settles" and "slides or tips".

    python benchmarks/run.py tolerances --n 100
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from harness import Row, share, suite

from bookshelf_env import sample_instance, verify
from solvers.mpcc import MPCCSolver

LIMITS = ((2.0, 0.05), (3.0, 0.1), (4.0, 0.1), (5.0, 0.15))  # (px, rad)


@dataclass(frozen=True)
class Args:
    n: int = field(default=100, metadata={"help": "instances (seeds 0..n-1)"})

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"tolerances needs n >= 1, got {self.n}")


@suite("tolerances", Args)
def run(args: Args) -> list[Row]:
    """Per feasible MPCC placement its motion in the stability test; pass shares per limit."""
    solver = MPCCSolver()
    rows: list[Row] = []
    moves, turns = [], []
    for seed in range(args.n):
        inst = sample_instance(np.random.default_rng(seed))
        result = solver.solve(inst, "manual")
        if result.placement is None:
            continue
        verdict = verify(inst, result.placement)
        if verdict.feasible:
            moves.append(verdict.stability.max_displacement)
            turns.append(verdict.stability.max_rotation)
            rows += [
                Row("max_displacement", moves[-1], "px", {"seed": seed}),
                Row("max_rotation", turns[-1], "rad", {"seed": seed}),
            ]
    m, t = np.array(moves), np.array(turns)
    rows.insert(0, share("geometrically_feasible", len(m), args.n, solver="mpcc manual guess"))
    for d, r in LIMITS:
        rows.append(share("passes", int(np.sum((m <= d) & (t <= r))), len(m), limit_px=d, limit_rad=r))
    if len(m) > 1:
        s = np.sort(m)
        k = int(np.argmax(np.diff(s)))
        rows += [Row("widest_gap_from", float(s[k]), "px"), Row("widest_gap_to", float(s[k + 1]), "px")]
    return rows
