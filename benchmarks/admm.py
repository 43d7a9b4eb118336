"""Benchmark the non-data-driven MINLP baselines: ADMM (formulation.md §7) and Bonmin (exact MIBLP).

For seeds 0..n-1 it draws ``sample_instance(np.random.default_rng(seed))``, solves each instance
from the manual guess, and judges the solver's final placement with ``bookshelf_env.verify`` (the
only judge of success). Per method it reports verified and solver-claimed success, iterations,
times (average and max over verified successes), the average objective over verified successes,
ADMM's per-block time shares, and why claimed solutions were rejected. ``--tune k`` first runs a
few ADMMSettings variants on the first k seeds. Parts can run separately (``--parts``); each part
stores per-instance records as JSONL under ``--cache`` and the report is built from all of them.

    python benchmarks/admm.py --n 100
    python benchmarks/admm.py --n 100 --parts bonmin --bonmin-n 40      # only Bonmin, 40 instances
    python benchmarks/admm.py --n 100 --parts report                    # rebuild the markdown
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bookshelf_env.generator import sample_instance
from bookshelf_env.verify import verify
from solvers.admm import ADMMSettings, ADMMSolver
from solvers.bonmin import BonminSettings, BonminSolver
from solvers.model import ModelConfig
from solvers.result import SolveResult

NOTES_MARKER = "<!-- analysis (hand-written; kept when the script rewrites the tables above) -->"
PAPER = "96.5% / 4.73 iterations / 260 ms avg / 1.29 s max / −7250; NLP > 70% of the time"


@dataclass
class Args:
    n: int = 100
    """number of instances for the main ADMM run (seeds 0..n-1)"""
    tune: int = 20
    """run the ADMMSettings variants on the first `tune` seeds (0 to skip)"""
    bonmin_n: int = 100
    """Bonmin on the first bonmin_n seeds"""
    bonmin_time_limit: float = 10.0
    """Bonmin wall-clock limit per instance, s"""
    parts: str = "tune,admm,admm_long,bonmin,report"
    """comma-separated parts to run: tune, admm, admm_long (max_iter 60), bonmin, report"""
    long_max_iter: int = 60
    """iteration cap of the admm_long part"""
    cache: str = "runs/admm_bench"
    """directory of the per-instance JSONL records"""
    out: str = "benchmarks/admm_results.md"
    """markdown report ('' to skip)"""


def _parse() -> Args:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    for f in dataclasses.fields(Args):
        kind = {"int": int, "float": float, "str": str}[
            f.type if isinstance(f.type, str) else f.type.__name__
        ]
        parser.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default)
    return Args(**vars(parser.parse_args()))


def tune_variants() -> dict[str, tuple[ADMMSettings, ModelConfig]]:
    """Settings tried on the tuning instances; the first is the default."""
    # the variants were measured against this base (s_z = 50, no stall rule); the last row is the default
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
        "solver_time": result.solver_time,
        "miqp_time": result.extras.get("miqp_time"), "nlp_time": result.extras.get("nlp_time"),
        "objective": None if verdict is None else verdict.objective,
        "solver_objective": result.objective,
        "kinds": sorted(verdict.kinds()) if (verdict is not None and result.found and not verified) else [],
        "max_violation": result.max_violation,
        "residual": result.extras.get("residual"),
        "residuals": [float(v) for v in result.extras.get("residuals", [])],
    }  # fmt: skip


def _tune_path(cache: Path, name: str) -> Path:
    import hashlib

    return cache / f"tune_{hashlib.sha1(name.encode()).hexdigest()[:10]}.jsonl"


def _run(path: Path, method: str, solver, seeds: range) -> list[dict]:
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            rec = json.loads(line)
            done[rec["seed"]] = rec
    with path.open("a") as fh:
        for seed in seeds:
            if seed in done:
                continue
            instance = sample_instance(np.random.default_rng(seed))
            rec = _record(method, seed, solver.solve(instance, "manual"), instance)
            done[seed] = rec
            fh.write(json.dumps(rec) + "\n")
            fh.flush()
            print(
                f"{method:>40s} seed {seed:3d}: found={rec['found']!s:5} verified={rec['verified']!s:5} "
                f"it={rec['trials']:2d} {rec['wall_time'] * 1e3:7.0f} ms {rec['status']}",
                flush=True,
            )
    return [done[s] for s in seeds if s in done]


def _load(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return sorted((json.loads(line) for line in path.read_text().splitlines()), key=lambda r: r["seed"])


def _fmt_ms(values: list[float]) -> str:
    return f"{np.mean(values) * 1e3:.0f}" if values else "–"


def summary_row(name: str, recs: list[dict], blocks: bool = True) -> str:
    n = len(recs)
    if n == 0:
        return f"| {name} | 0 | – |"
    ver = [r for r in recs if r["verified"]]
    claimed = [r for r in recs if r["found"]]
    t_ver = [r["wall_time"] for r in ver]
    kinds = Counter(k for r in recs for k in r["kinds"])
    if blocks and recs[0].get("miqp_time") is not None:
        miqp = sum(r["miqp_time"] for r in recs)
        nlp = sum(r["nlp_time"] for r in recs)
        share = f"{miqp / (miqp + nlp):.0%} / {nlp / (miqp + nlp):.0%}"
    else:
        share = "–"
    return (
        f"| {name} | {n} | {len(ver) / n:.1%} | {len(claimed) / n:.1%} "
        f"| {np.mean([r['trials'] for r in claimed]) if claimed else float('nan'):.2f} "
        f"| {np.mean([r['trials'] for r in recs]):.2f} "
        f"| {np.median([r['wall_time'] for r in recs]) * 1e3:.0f} | {_fmt_ms(t_ver)} "
        f"| {max(t_ver) * 1e3 if t_ver else float('nan'):.0f} "
        f"| {np.mean([r['objective'] for r in ver]) if ver else float('nan'):.0f} | {share} "
        f"| {sum(1 for r in recs if r['found'] and not r['verified'])} "
        f"| {sum(1 for r in recs if not r['found'] and r['last_iterate_verified'])} "
        f"| {', '.join(f'{k} {c}' for k, c in kinds.most_common()) or '–'} |"
    )


HEADER = (
    "| method | instances | verified | claimed | avg iterations (claimed) | avg iterations (all) "
    "| median ms (all) | avg ms (verified) | max ms (verified) | avg objective (verified) "
    "| time MIQP / NLP | claimed, rejected | unclaimed, last iterate verified | rejection kinds |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def _machine() -> str:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, nproc {os.cpu_count()}, Python {platform.python_version()}"


def report(args: Args, cache: Path, started: str, load_start: str) -> str:
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    admm = _load(cache / "admm.jsonl")
    bonmin = _load(cache / "bonmin.jsonl")
    lines = [
        "# ADMM and Bonmin benchmark (non-data-driven MINLP baselines, manual initial guess)",
        "",
        f"- command: `python benchmarks/admm.py --n {args.n}` (parts run: {args.parts})",
        f"- date: {started} UTC (report written {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC); "
        f"commit: {commit} plus the uncommitted files of this benchmark",
        f"- machine: {_machine()}; load average {load_start} at the start, "
        f"{' '.join(f'{v:.2f}' for v in os.getloadavg())} at the end (shared machine: times are noisy)",
        "- instances: seeds 0..n-1, `sample_instance(np.random.default_rng(seed))`; paper-faithful model "
        "(M = 1e4, δ = 1.5 px, ε_θ = 0.05, paper right-wall window) unless a row says otherwise",
        "- verified = `bookshelf_env.verify(...).success` on the solver's placement *and* the solver's "
        "claim; "
        "claimed = the algorithm's own convergence claim (ADMM: NLP block solved, scaled residual ≤ tol and "
        "exact rows within exact_tol; Bonmin: status SUCCESS). Times: wall clock of `solve`, model built "
        "beforehand (not included). Averages/maxima marked (verified) are over verified successes.",
        f"- paper (Table I, Gurobi + KNITRO, 400 instances, i7-7800X): {PAPER}",
        "",
        "## Main run",
        "",
        HEADER,
        summary_row("ADMM, default ADMMSettings() (max_iter 20)", admm),
        summary_row(
            f"ADMM, max_iter {args.long_max_iter}", _load(cache / f"admm_max_iter{args.long_max_iter}.jsonl")
        ),
        summary_row(f"Bonmin B-BB, time limit {args.bonmin_time_limit:g} s", bonmin, blocks=False),
        "",
    ]
    if bonmin:
        times = [r["wall_time"] for r in bonmin]
        ver_t = [r["wall_time"] for r in bonmin if r["verified"]]
        lines += [
            f"Bonmin: {len(bonmin)} instances; time median {np.median(times):.2f} s, "
            f"mean {np.mean(times):.2f} s, "
            f"max {max(times):.2f} s (all); verified median "
            f"{np.median(ver_t) if ver_t else float('nan'):.2f} s. Statuses: "
            + ", ".join(f"{k} {c}" for k, c in Counter(r["status"] for r in bonmin).most_common()),
            "",
        ]
    if admm:
        lines += [
            "ADMM statuses: "
            + ", ".join(f"{k} {c}" for k, c in Counter(r["status"] for r in admm).most_common()),
            "",
        ]
        both = {r["seed"]: r for r in bonmin}
        common = [r for r in admm if r["seed"] in both and r["verified"] and both[r["seed"]]["verified"]]
        if common:
            diff = [r["objective"] - both[r["seed"]]["objective"] for r in common]
            lines += [
                f"On the {len(common)} instances both verified: ADMM objective − Bonmin objective: mean "
                f"{np.mean(diff):.1f}, median {np.median(diff):.1f}, max {max(diff):.1f} px²",
                "",
            ]
    tuned = {name: _load(_tune_path(cache, name)) for name in tune_variants()}
    if any(tuned.values()):
        lines += [f"## Tuning (seeds 0..{args.tune - 1})", "", HEADER]
        lines += [summary_row(name, recs) for name, recs in tuned.items() if recs]
        lines += [""]
    return "\n".join(lines)


def main() -> None:
    args = _parse()
    parts = set(args.parts.split(","))
    unknown = parts - {"tune", "admm", "admm_long", "bonmin", "report"}
    if unknown:
        sys.exit(f"unknown parts {sorted(unknown)}")
    cache = Path(args.cache)
    cache.mkdir(parents=True, exist_ok=True)
    started = f"{dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M}"
    load_start = " ".join(f"{v:.2f}" for v in os.getloadavg())
    t0 = time.perf_counter()
    if "tune" in parts and args.tune > 0:
        for name, (settings, config) in tune_variants().items():
            _run(_tune_path(cache, name), name, ADMMSolver(settings, config), range(args.tune))
    if "admm" in parts:
        _run(cache / "admm.jsonl", "admm", ADMMSolver(), range(args.n))
    if "admm_long" in parts:
        solver = ADMMSolver(ADMMSettings(max_iter=args.long_max_iter))
        _run(cache / f"admm_max_iter{args.long_max_iter}.jsonl", "admm_long", solver, range(args.n))
    if "bonmin" in parts:
        solver = BonminSolver(BonminSettings(time_limit=args.bonmin_time_limit))
        _run(cache / "bonmin.jsonl", "bonmin", solver, range(args.bonmin_n))
    print(f"parts {sorted(parts)} done in {time.perf_counter() - t0:.0f} s")
    if "report" in parts:
        text = report(args, cache, started, load_start)
        print(text)
        if args.out:
            out = Path(args.out)
            # keep the hand-written analysis below the marker across re-runs
            kept = (
                out.read_text().split(NOTES_MARKER, 1)[1]
                if out.exists() and NOTES_MARKER in out.read_text()
                else ""
            )
            out.write_text(text + "\n\n" + NOTES_MARKER + kept.rstrip() + "\n")


if __name__ == "__main__":
    main()
