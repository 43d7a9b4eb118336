"""Benchmark the MPCC (formulation.md §6) with the zero and the manual initial guess.

For seeds 0..n-1 it draws ``sample_instance(np.random.default_rng(seed))``, solves each instance
once per method, and judges every finite result with ``bookshelf_env.verify`` (the only judge
of success). It reports, per method, the verified and the solver-claimed success rates, wall
times, the average objective, the worst exact-constraint violation of solver-claimed solutions and
the disagreements between claim and verdict; then IPOPT iteration counts of cold solves against
warm starts from each instance's own optimum. Results go to stdout and a markdown file.

    python benchmarks/mpcc.py --n 100
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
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
from bookshelf_env.instance import Instance
from bookshelf_env.verify import verify
from solvers.model import FAMILIES, ModelConfig
from solvers.mpcc import MPCCSettings, MPCCSolver
from solvers.result import SolveResult

PAPER = {  # Table I (KNITRO, i7-7800X, 400 instances)
    "zero": "<1% / – / – / –",
    "manual": "78.25% / 29 ms / 198 ms / −8620",
}


@dataclass
class Args:
    n: int = 100
    """number of instances (seeds 0..n-1)"""
    out: str = "benchmarks/mpcc_results.md"
    """markdown file to write ('' to skip)"""
    time_limit: float = 10.0
    """IPOPT wall-clock limit per solve, s"""
    max_iter: int = 1000
    """IPOPT iteration cap"""
    options: bool = True
    """also run the manual guess with the §10 options (symmetric wall, bound-derived big-M)"""
    sqp_n: int = 20
    """run the manual guess with casadi's sqpmethod (qrqp, L-BFGS) on the first sqp_n instances"""


@dataclass
class Row:
    """One (method, instance) outcome."""

    seed: int
    result: SolveResult
    verified: bool
    verdict_kinds: tuple[str, ...]
    flagged_modes: tuple[str, ...] = ()  # modes of the books verify flagged, e.g. "KL on neighbour"
    cost: float = float("nan")  # px², true squared displacement of the stored books (verify)


def _parse() -> Args:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    for f in dataclasses.fields(Args):
        kind = (
            f.type
            if isinstance(f.type, type)
            else {"int": int, "float": float, "str": str, "bool": bool}[f.type]
        )
        if kind is bool:
            parser.add_argument(
                f"--{f.name.replace('_', '-')}", action=argparse.BooleanOptionalAction, default=f.default
            )
        else:
            parser.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default)
    return Args(**vars(parser.parse_args()))


def _run_one(solver: MPCCSolver, seed: int, inst: Instance, guess: str) -> Row:
    res = solver.solve(inst, guess)
    placement = res.placement if res.found else res.extras.get("last_placement")
    if placement is not None and np.all(np.isfinite(placement)):
        verdict = verify(inst, placement)
        flagged = sorted({b for v in verdict.violations for b in v.books})
        modes = tuple(sorted({_mode_name(solver, inst, res, b) for b in flagged}))
        return Row(seed, res, verdict.success, tuple(sorted(verdict.kinds())), modes, verdict.cost)
    return Row(seed, res, False, ("no_placement",))


def _mode_name(solver: MPCCSolver, inst: Instance, res: SolveResult, book: int) -> str:
    """The solved mode of one book, with what a leaning book leans on."""
    if res.binaries is None:
        return "?"
    lay = solver.model_for(inst).layout
    modes = lay.modes(book)
    mode = max(modes, key=lambda m: res.binaries[lay.z(book, m) - lay.z_start])
    if book == lay.in_hand:
        return f"in-hand {mode}"
    if mode in ("KL", "KR"):
        wall = (mode == "KL" and book == 0) or (mode == "KR" and book == inst.n_books - 1)
        return f"{mode} on {'wall' if wall else 'neighbour'}"
    return mode


def _summary(name: str, rows: list[Row]) -> dict[str, str]:
    n = len(rows)
    claimed = [r for r in rows if r.result.found]
    verified = [r for r in rows if r.result.found and r.verified]
    t_all = np.array([r.result.wall_time for r in rows]) * 1e3
    t_ok = np.array([r.result.wall_time for r in verified]) * 1e3
    viol = [r.result.max_violation for r in claimed if r.result.max_violation is not None]
    worst = Counter()
    for r in claimed:
        fam = max((k for k in FAMILIES), key=lambda k: r.result.violations.get(k, 0.0))
        worst[fam] += r.result.max_violation > 1e-6
    claimed_rejected = [r for r in claimed if not r.verified]
    unclaimed_accepted = [r for r in rows if not r.result.found and r.verified]
    reasons = Counter(k for r in claimed_rejected for k in r.verdict_kinds)
    culprits = Counter(" + ".join(r.flagged_modes) for r in claimed_rejected)
    statuses = Counter(r.result.status for r in rows)
    fmt = lambda a: f"{a:.0f}" if np.isfinite(a) else "–"  # noqa: E731
    return {
        "method": name,
        "verified": f"{100 * len(verified) / n:.1f}%",
        "claimed": f"{100 * len(claimed) / n:.1f}%",
        "median ms (all)": fmt(np.median(t_all)),
        "median ms (verified)": fmt(np.median(t_ok)) if len(t_ok) else "–",
        "avg ms (verified)": fmt(t_ok.mean()) if len(t_ok) else "–",
        "max ms (verified)": fmt(t_ok.max()) if len(t_ok) else "–",
        "avg objective (verified)": fmt(np.mean([r.result.objective for r in verified])) if verified else "–",
        "avg cost px² (verified)": fmt(np.mean([r.cost for r in verified])) if verified else "–",
        "max exact viol. (claimed)": f"{max(viol):.1e}" if viol else "–",
        "claimed, rejected": str(len(claimed_rejected)),
        "unclaimed, verified": str(len(unclaimed_accepted)),
        "_reasons": ", ".join(f"{k} {v}" for k, v in reasons.most_common()) or "–",
        "_culprits": "; ".join(f"{k}: {v}" for k, v in culprits.most_common()) or "–",
        "_statuses": ", ".join(f"{k} {v}" for k, v in statuses.most_common()),
        "_violating_family": ", ".join(f"{k} {v}" for k, v in worst.most_common() if v) or "–",
    }


def _warm_starts(solver: MPCCSolver, instances: list[Instance], rows: list[Row]) -> dict[str, str]:
    """IPOPT iterations cold (manual guess) vs warm from the instance's own optimum."""
    cold, primal, dual, same = [], [], [], 0
    t_cold, t_dual = [], []
    for r in rows:
        if not r.result.found:
            continue
        inst = instances[r.seed]
        w_primal = solver.solve(inst, r.result.x)  # primal only, cold IPOPT options
        w_dual = solver.solve(inst, r.result)  # primal-dual, warm_start_options
        cold.append(r.result.iterations)
        primal.append(w_primal.iterations)
        dual.append(w_dual.iterations)
        t_cold.append(r.result.wall_time * 1e3)
        t_dual.append(w_dual.wall_time * 1e3)
        # the in-hand book has no objective term, so only the stored books and f must agree
        n = inst.n_books
        if (
            w_dual.found
            and np.abs(w_dual.placement[:n] - r.result.placement[:n]).max() < 1e-3
            and abs(w_dual.objective - r.result.objective) < 1e-3
        ):
            same += 1
    q = lambda a: f"median {np.median(a):.0f}, mean {np.mean(a):.1f}, max {np.max(a):.0f}"  # noqa: E731
    return {
        "instances": str(len(cold)),
        "cold (manual guess)": q(cold) + f"; median {np.median(t_cold):.0f} ms",
        "warm, primal x only": q(primal),
        "warm, primal-dual": q(dual) + f"; median {np.median(t_dual):.0f} ms",
        "primal-dual warm start returned the same stored poses (1e-3 px) and objective (1e-3 px²)": (
            f"{same}/{len(cold)} (the in-hand book, free in f, may drift)"
        ),
    }


def _machine() -> str:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return f"{cpu}, nproc {os.cpu_count()}, Python {platform.python_version()}, load average {load}"


def _commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        )
        return out.stdout.strip() or "no commit yet"
    except OSError:
        return "unknown"


def _table(summaries: list[dict[str, str]], keys: list[str]) -> list[str]:
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(s[k] for k in keys) + " |" for s in summaries]
    return lines


def main() -> None:
    args = _parse()
    import casadi

    load_start = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    settings = MPCCSettings(time_limit=args.time_limit, max_iter=args.max_iter)
    t0 = time.perf_counter()
    instances = [sample_instance(np.random.default_rng(seed)) for seed in range(args.n)]
    print(f"generated {args.n} instances in {time.perf_counter() - t0:.1f} s", flush=True)
    paper = MPCCSolver(settings)
    methods = [("zero", paper, "zero"), ("manual", paper, "manual")]
    # not in the paper: Θ's own stored poses, the in-hand book upright at the centre (no privilege)
    methods += [("theta (ours)", paper, "theta")]
    if args.options:
        methods += [
            ("manual, symmetric wall", MPCCSolver(settings, ModelConfig(right_wall="symmetric")), "manual"),
            ("manual, bound-derived M", MPCCSolver(settings, ModelConfig(big_m_rule="bounds")), "manual"),
            (
                "manual, both options",
                MPCCSolver(settings, ModelConfig(right_wall="symmetric", big_m_rule="bounds")),
                "manual",
            ),
        ]
        adaptive = dataclasses.replace(settings, plugin_options={"ipopt.mu_strategy": "adaptive"})
        methods += [("manual, IPOPT mu_strategy adaptive", MPCCSolver(adaptive), "manual")]
    if args.sqp_n > 0:
        sqp = MPCCSettings(
            plugin="sqpmethod",
            max_iter=args.max_iter,
            time_limit=args.time_limit,
            plugin_options={"hessian_approximation": "limited-memory"},
        )
        n_sqp = min(args.sqp_n, args.n)
        methods += [(f"manual, sqpmethod L-BFGS (first {n_sqp})", MPCCSolver(sqp), "manual")]
    summaries = []
    for _, solver, _ in methods:  # build every NLP before any timing
        solver.model_for(instances[0])
    # methods interleaved per instance, so a change in machine load hits them all alike
    all_rows = {name: [] for name, _, _ in methods}
    t0 = time.perf_counter()
    for seed, inst in enumerate(instances):
        for name, solver, guess in methods:
            if solver.settings.plugin == "sqpmethod" and seed >= args.sqp_n:
                continue  # slow when it fails (seconds per instance): a subset only
            all_rows[name].append(_run_one(solver, seed, inst, guess))
        if (seed + 1) % 10 == 0:
            print(f"{seed + 1}/{args.n} instances, {time.perf_counter() - t0:.0f} s", flush=True)
    for name, _, _ in methods:
        summaries.append(_summary(name, all_rows[name]))
        print(f"{name}: {summaries[-1]}", flush=True)
    warm = _warm_starts(paper, instances, all_rows["manual"])
    print("warm starts:", warm, flush=True)

    keys = [k for k in summaries[0] if not k.startswith("_")]
    by_name = {s["method"]: s for s in summaries}
    comparison = [
        "| method | success | avg time | max time | avg objective |",
        "|---|---|---|---|---|",
        "| paper, zero guess (KNITRO claim) | <1% | / | / | / |",
        f"| ours, zero guess: IPOPT claim / verified | {by_name['zero']['claimed']} / "
        f"{by_name['zero']['verified']} | – | – | – |",
        "| paper, manual guess (KNITRO claim) | 78.25% | 29 ms | 198 ms | −8620 |",
        f"| ours, manual guess: IPOPT claim / verified (times, objective over verified) | "
        f"{by_name['manual']['claimed']} / {by_name['manual']['verified']} | "
        f"{by_name['manual']['avg ms (verified)']} ms | {by_name['manual']['max ms (verified)']} ms | "
        f"{by_name['manual']['avg objective (verified)']} |",
    ]
    command = "python " + " ".join([sys.argv[0], *sys.argv[1:]])
    lines = [
        "# MPCC benchmark (zero and manual initial guess)",
        "",
        f"- command: `{command}`",
        f"- date: {dt.datetime.now(dt.UTC).strftime('%Y-%m-%d %H:%M UTC')}; commit: {_commit()}",
        f"- machine: {_machine()} at the end, {load_start} at the start (a shared machine: times are noisy)",
        f"- solver: casadi {casadi.__version__} nlpsol IPOPT (MUMPS), max_iter {args.max_iter}, "
        f"time limit {args.time_limit} s; ε = {settings.complementarity_eps}; paper-faithful model "
        "(M = 1e4, δ = 1.5 px, ε_θ = 0.05, right-wall window [Rt − δ, Rt + δ]) unless the row says",
        f"- instances: seeds 0..{args.n - 1}, `sample_instance(np.random.default_rng(seed))`",
        "- verified = `bookshelf_env.verify(...).success` on the solver's placement; claimed = IPOPT "
        "`success`. Times are wall clock of `solve` (NLP built once beforehand, not included).",
        "- paper (Table I, KNITRO, 400 instances, i7-7800X): zero guess <1%; manual guess 78.25%, "
        "29 ms average, 198 ms max, objective −8620",
        "",
        *comparison,
        "",
        "All methods (interleaved per instance):",
        "",
        *_table(summaries, keys),
        "",
        "Columns: *claimed, rejected* = IPOPT reports success but verify rejects the placement; "
        "*unclaimed, verified* = IPOPT reports failure but its last iterate's poses pass verify "
        "(verify judges poses only, not the mode binaries). *max exact viol.* is the largest "
        "violation of the exact MIBLP rows A–L at the returned x with z rounded (px or unitless); "
        "with M = 1e4 the complementarity slack alone allows ≈ 2·M·ε = 2e-4. Averages and maxima "
        "marked (verified) are over verified successes, as the paper's max time is over successes.",
        "",
        "Why solver-claimed solutions were rejected by verify (violation kinds, counted per instance):",
        "",
        *[f"- {s['method']}: {s['_reasons']}" for s in summaries],
        "",
        "Solved mode of the books verify flagged in those rejections (instances):",
        "",
        *[f"- {s['method']}: {s['_culprits']}" for s in summaries],
        "",
        "Solver statuses:",
        "",
        *[f"- {s['method']}: {s['_statuses']}" for s in summaries],
        "",
        "Family with the largest exact violation (> 1e-6) among claimed solutions:",
        "",
        *[f"- {s['method']}: {s['_violating_family']}" for s in summaries],
        "",
        "Warm start from each instance's own optimum (manual-guess solutions; IPOPT iterations):",
        "",
        *[f"- {k}: {v}" for k, v in warm.items()],
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
