"""ADMM's weights and convergence test, chosen on training seeds (issue 26).

The paper says it tuned its weights G and gives no values; its success is "converged". This suite
measures each candidate setting on seeds below TEST_SEED_OFFSET (never test seeds): claimed
success (the solver's convergence, the paper's rule), verified success (``verify``), iterations
of the claimed runs, time and objective. The settings (``ADMMSettings`` fields) are
``binary_scale`` (px per unit of z in the consensus weight; None: the big-M, 1e4) and
``exact_tol`` (the strict claim's check of the exact rows A–L at rounded z; None: off, the paper's
kind of rule: consensus residual within ``tol`` and the NLP block solved). The settings run
interleaved, instance by instance, so their times compare; one JSON line per (setting, seed) under
``--cache`` makes a rerun resume.

    python benchmarks/run.py admm_sweep --first 0 --n 150
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookplace import SolverPolicy
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, shelf_for, verify
from solvers.admm import ADMMSettings, ADMMSolver

GRID: dict[str, dict] = {
    "strict (binary_scale=M, exact_tol=1e-3)": dict(binary_scale=None, exact_tol=1e-3),
    "binary_scale=M, exact_tol=None": dict(binary_scale=None, exact_tol=None),
    "binary_scale=100, exact_tol=1e-3": dict(binary_scale=100.0, exact_tol=1e-3),
    "binary_scale=100, exact_tol=None": dict(binary_scale=100.0, exact_tol=None),
    "binary_scale=10, exact_tol=1e-3": dict(binary_scale=10.0, exact_tol=1e-3),
    "binary_scale=10, exact_tol=None": dict(binary_scale=10.0, exact_tol=None),
    "binary_scale=1, exact_tol=1e-3": dict(binary_scale=1.0, exact_tol=1e-3),
    "binary_scale=1, exact_tol=None": dict(binary_scale=1.0, exact_tol=None),
    "binary_scale=10, exact_tol=0.5": dict(binary_scale=10.0, exact_tol=0.5),
    "binary_scale=10, exact_tol=1": dict(binary_scale=10.0, exact_tol=1.0),
    "binary_scale=10, exact_tol=2": dict(binary_scale=10.0, exact_tol=2.0),
}


@dataclass(frozen=True)
class Args:
    first: int = field(default=0, metadata={"help": "first training seed"})
    n: int = field(default=150, metadata={"help": "training seeds first .. first + n - 1"})
    settings: tuple[str, ...] = field(default=tuple(GRID), metadata={"help": "names of GRID's settings"})
    cache: Path = field(default=Path("runs/bench/admm_sweep"), metadata={"help": "per-run JSON lines"})

    def __post_init__(self) -> None:
        if self.first < 0 or self.n < 1 or self.first + self.n > TEST_SEED_OFFSET:
            raise ValueError(
                f"admm_sweep seeds must be training seeds (0 <= first, first + n <= {TEST_SEED_OFFSET}), "
                f"got first={self.first}, n={self.n}"
            )
        unknown = [s for s in self.settings if s not in GRID]
        if unknown:
            raise ValueError(f"admm_sweep --settings: unknown {unknown}; known: {list(GRID)}")


@suite("admm_sweep", Args)
def run(args: Args) -> list[Row]:
    """Per setting: claimed and verified success, iterations, time and objective on training seeds."""
    args.cache.mkdir(parents=True, exist_ok=True)
    path = args.cache / "records.jsonl"
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except json.JSONDecodeError:
                continue  # a torn last line
            done[(r["config"], r["seed"])] = r
    seeds = range(args.first, args.first + args.n)
    policies = {
        name: SolverPolicy(ADMMSolver(ADMMSettings(**GRID[name])), guess="manual", shelf=shelf_for(3))
        for name in args.settings
    }
    with path.open("a") as sink:
        for seed in seeds:
            if all((name, seed) in done for name in policies):
                continue
            inst = sample_instance(np.random.default_rng(seed), GeneratorConfig())
            for name, policy in policies.items():
                if (name, seed) in done:
                    continue
                res = policy.solve(inst)
                v = verify(inst, res.placement) if res.placement is not None else None
                rec = {
                    "config": name, "seed": seed, "claimed": bool(res.found),
                    "verified": bool(v is not None and v.success), "status": res.status,
                    "iterations": res.iterations, "time_s": res.wall_time,
                    "objective": None if v is None else v.objective,
                }  # fmt: skip
                sink.write(json.dumps(rec) + "\n")
                sink.flush()
                done[(name, seed)] = rec
    rows: list[Row] = []
    for name in args.settings:
        mine = [done[(name, s)] for s in seeds if (name, s) in done]
        claimed = [r for r in mine if r["claimed"]]
        verified = [r for r in mine if r["verified"]]
        p = {"setting": name}
        iterations = np.mean([r["iterations"] for r in claimed]) if claimed else None
        objective = np.mean([r["objective"] for r in verified]) if verified else None
        rows += [
            share("claimed", len(claimed), len(mine), **p),
            share("verified", len(verified), len(mine), **p),
            Row("avg_iterations_claimed", iterations, "", p),
            Row("median_time", np.median([r["time_s"] for r in mine]) * 1e3, "ms", p),
            Row("avg_objective_verified", objective, "px²", p),
        ]
    return rows
