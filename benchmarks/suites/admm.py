"""The non-data-driven MINLP baselines: ADMM (formulation.md §7) and Bonmin (the exact MIBLP), issue 6.

For seeds 0..n-1 it draws ``sample_instance(np.random.default_rng(seed))``, solves each instance
from the manual guess and judges the final placement (the last iterate when unclaimed) with
``verify``. Parts (``--parts``): ``tune`` runs ADMMSettings variants on the first ``--tune``
seeds; ``admm`` the default; ``admm_long`` an iteration cap of ``--long-max-iter``; ``bonmin``
Bonmin on the first ``--bonmin-n`` seeds. Each part keeps one JSON line per instance under
``--cache`` (a rerun resumes), and the rows are built from every record there: per method
verified and claimed shares, iterations, times, objective, ADMM's MIQP / NLP time shares, claims
rejected, unclaimed runs whose last iterate verifies, rejection kinds and statuses; and ADMM's
objective against Bonmin's where both verify. The historical report with its hand-written
analysis is benchmarks/admm_results.md.

    python benchmarks/run.py admm --n 100
    python benchmarks/run.py admm --n 100 --parts bonmin --bonmin-n 40
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookshelf_env.generator import sample_instance
from bookshelf_env.verify import verify
from solvers.admm import ADMMSettings, ADMMSolver
from solvers.bonmin import BonminSettings, BonminSolver
from solvers.model import ModelConfig
from solvers.result import SolveResult

PARTS = ("tune", "admm", "admm_long", "bonmin")


@dataclass(frozen=True)
class Args:
    n: int = field(default=100, metadata={"help": "instances of the main ADMM run (seeds 0..n-1)"})
    tune: int = field(default=20, metadata={"help": "ADMMSettings variants on the first `tune` seeds"})
    bonmin_n: int = field(default=100, metadata={"help": "Bonmin on the first bonmin_n seeds"})
    bonmin_time_limit: float = field(default=10.0, metadata={"help": "Bonmin wall-clock limit, s"})
    parts: tuple[str, ...] = field(default=PARTS, metadata={"help": f"parts to run: {' '.join(PARTS)}"})
    long_max_iter: int = field(default=60, metadata={"help": "iteration cap of the admm_long part"})
    cache: Path = field(default=Path("runs/bench/admm"), metadata={"help": "per-instance JSON lines"})

    def __post_init__(self) -> None:
        unknown = set(self.parts) - set(PARTS)
        if unknown:
            raise ValueError(f"admm --parts must be among {PARTS}, got {sorted(unknown)}")
        if min(self.n, self.bonmin_n) < 1 or self.tune < 0:
            raise ValueError(
                f"admm needs n, bonmin_n >= 1 and tune >= 0, got {self.n}, {self.bonmin_n}, {self.tune}"
            )


def tune_variants() -> dict[str, tuple[ADMMSettings, ModelConfig]]:
    """Settings tried on the tuning instances, measured against the base (s_z = 50, no stall rule)."""
    base, paper = ADMMSettings(binary_scale=50.0, stall_iter=None), ModelConfig()
    return {
        "base (ρ=1, γ=2, s_unit=s_z=50, no stall rule)": (base, paper),
        "γ=1.2": (dataclasses.replace(base, gamma=1.2), paper),
        "γ=1 (no growth)": (dataclasses.replace(base, gamma=1.0), paper),
        "γ=5": (dataclasses.replace(base, gamma=5.0), paper),
        "ρ=0.1": (dataclasses.replace(base, rho=0.1), paper),
        "ρ=10": (dataclasses.replace(base, rho=10.0), paper),
        "s_unit=10": (dataclasses.replace(base, unit_scale=10.0), paper),
        "s_z=500": (dataclasses.replace(base, binary_scale=500.0), paper),
        "s_z=1e4 (= M)": (dataclasses.replace(base, binary_scale=1e4), paper),
        "s_z=1e4, γ=5": (dataclasses.replace(base, binary_scale=1e4, gamma=5.0), paper),
        "s_z=1e4, ρ=10": (dataclasses.replace(base, binary_scale=1e4, rho=10.0), paper),
        "NLP block with Σz = 1 rows": (dataclasses.replace(base, nlp_mode_sums=True), paper),
        "bound-derived M (396 px)": (base, ModelConfig(big_m_rule="bounds")),
        "final default: s_z = M, stall_iter=5": (ADMMSettings(), paper),
        "final default, max_iter=60": (ADMMSettings(max_iter=60), paper),
    }


def _record(method: str, seed: int, result: SolveResult, instance) -> dict:
    placement = result.placement if result.placement is not None else result.extras.get("last_placement")
    verdict = verify(instance, placement) if placement is not None else None
    verified = bool(result.found and verdict is not None and verdict.success)
    return {
        "method": method, "seed": seed, "found": bool(result.found), "verified": verified,
        "last_iterate_verified": bool(verdict is not None and verdict.success),
        "status": result.status, "trials": result.trials, "wall_time": result.wall_time,
        "miqp_time": result.extras.get("miqp_time"), "nlp_time": result.extras.get("nlp_time"),
        "objective": None if verdict is None else verdict.objective,
        "kinds": sorted(verdict.kinds()) if (verdict is not None and result.found and not verified) else [],
    }  # fmt: skip


def _records(path: Path, method: str, solver, seeds: range) -> list[dict]:
    """The records of ``seeds``, solving the ones ``path`` does not hold yet (appended as they come)."""
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            if line.strip():
                rec = json.loads(line)
                done[rec["seed"]] = rec
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a") as fh:
        for seed in seeds:
            if seed not in done:
                instance = sample_instance(np.random.default_rng(seed))
                done[seed] = _record(method, seed, solver.solve(instance, "manual"), instance)
                fh.write(json.dumps(done[seed]) + "\n")
                fh.flush()
    return [done[s] for s in seeds]


def summary(method: str, recs: list[dict]) -> list[Row]:
    """The rows of one method's records."""
    n, p = len(recs), {"method": method}
    if n == 0:
        return []
    ver = [r for r in recs if r["verified"]]
    claimed = [r for r in recs if r["found"]]
    t_ver = [r["wall_time"] * 1e3 for r in ver]
    rows = [
        share("verified", len(ver), n, **p),
        share("claimed", len(claimed), n, **p),
        Row("iterations_claimed", float(np.mean([r["trials"] for r in claimed])) if claimed else None, "", p),
        Row("iterations_all", float(np.mean([r["trials"] for r in recs])), "", p),
        Row("median_all", float(np.median([r["wall_time"] for r in recs])) * 1e3, "ms", p),
        Row("mean_verified", float(np.mean(t_ver)) if t_ver else None, "ms", p),
        Row("max_verified", max(t_ver) if t_ver else None, "ms", p),
        Row("objective_verified", float(np.mean([r["objective"] for r in ver])) if ver else None, "", p),
        Row("claimed_rejected", sum(1 for r in recs if r["found"] and not r["verified"]), "", p),
        Row(
            "unclaimed_last_iterate_verified",
            sum(1 for r in recs if not r["found"] and r["last_iterate_verified"]),
            "",
            p,
        ),
    ]
    if recs[0].get("miqp_time") is not None:
        miqp, nlp = sum(r["miqp_time"] for r in recs), sum(r["nlp_time"] for r in recs)
        rows += [
            Row("miqp_time_share", 100 * miqp / (miqp + nlp), "%", p),
            Row("nlp_time_share", 100 * nlp / (miqp + nlp), "%", p),
        ]
    rows += [
        Row("rejected_by_kind", c, "", {**p, "kind": k})
        for k, c in Counter(k for r in recs for k in r["kinds"]).most_common()
    ]
    rows += [
        Row("status", c, "", {**p, "status": k}) for k, c in Counter(r["status"] for r in recs).most_common()
    ]
    return rows


@suite("admm", Args)
def run(args: Args) -> list[Row]:
    """ADMM (default, a longer cap, tuning variants) and Bonmin from the manual guess, judged by verify."""
    cache = args.cache
    rows: list[Row] = []
    if "tune" in args.parts and args.tune > 0:
        for name, (settings, config) in tune_variants().items():
            path = cache / f"tune_{hashlib.sha1(name.encode()).hexdigest()[:10]}.jsonl"
            recs = _records(path, name, ADMMSolver(settings, config), range(args.tune))
            rows += [dataclasses.replace(r, params={**r.params, "part": "tune"}) for r in summary(name, recs)]
    admm: list[dict] = []
    if "admm" in args.parts:
        admm = _records(cache / "admm.jsonl", "admm", ADMMSolver(), range(args.n))
        rows += summary("admm, default ADMMSettings() (max_iter 20)", admm)
    if "admm_long" in args.parts:
        solver = ADMMSolver(ADMMSettings(max_iter=args.long_max_iter))
        recs = _records(
            cache / f"admm_max_iter{args.long_max_iter}.jsonl", "admm_long", solver, range(args.n)
        )
        rows += summary(f"admm, max_iter {args.long_max_iter}", recs)
    if "bonmin" in args.parts:
        solver = BonminSolver(BonminSettings(time_limit=args.bonmin_time_limit))
        bonmin = _records(cache / "bonmin.jsonl", "bonmin", solver, range(args.bonmin_n))
        name = f"bonmin B-BB, time limit {args.bonmin_time_limit:g} s"
        rows += summary(name, bonmin)
        times = [r["wall_time"] for r in bonmin]
        rows += [
            Row("median_all_s", float(np.median(times)), "s", {"method": name}),
            Row("mean_all_s", float(np.mean(times)), "s", {"method": name}),
            Row("max_all_s", float(np.max(times)), "s", {"method": name}),
        ]
        both = {r["seed"]: r for r in bonmin}
        common = [r for r in admm if r["seed"] in both and r["verified"] and both[r["seed"]]["verified"]]
        if common:
            diff = [r["objective"] - both[r["seed"]]["objective"] for r in common]
            p = {"instances": len(common), "what": "ADMM − Bonmin objective where both verify"}
            rows += [
                Row("objective_diff_mean", float(np.mean(diff)), "px²", p),
                Row("objective_diff_median", float(np.median(diff)), "px²", p),
                Row("objective_diff_max", float(max(diff)), "px²", p),
            ]
    return rows
