"""The MPCC (formulation.md §6) with the zero, the manual and the Θ initial guess (issue 3).

For seeds 0..n-1 it draws ``sample_instance(np.random.default_rng(seed))`` and solves each
instance once per method, the methods interleaved per instance (a change in load hits them
alike), every NLP built before timing. Every finite result (the last iterate when IPOPT fails) is
judged by ``verify``. Per method: verified and IPOPT-claimed shares, wall times (all; verified),
average objective and cost over verified successes, the worst exact-constraint violation of
claimed solutions, claims that verify rejects and failures whose last iterate verifies, and the
rejections by violation kind, by the flagged books' modes and by solver status. Then IPOPT's
iterations cold against warm starts from each instance's own optimum. Methods beyond the paper's
two: the Θ guess, the §10 model options (symmetric right wall, bound-derived big-M), IPOPT's
adaptive μ, and casadi's sqpmethod (L-BFGS) on the first ``--sqp-n`` instances.

    python benchmarks/run.py mpcc --n 100
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from harness import Row, share, suite

from bookshelf_env.generator import sample_instance
from bookshelf_env.instance import Instance
from bookshelf_env.verify import verify
from solvers.model import FAMILIES, ModelConfig
from solvers.mpcc import MPCCSettings, MPCCSolver
from solvers.result import SolveResult


@dataclass(frozen=True)
class Args:
    n: int = field(default=100, metadata={"help": "instances (seeds 0..n-1)"})
    time_limit: float = field(default=10.0, metadata={"help": "IPOPT wall-clock limit per solve, s"})
    max_iter: int = field(default=1000, metadata={"help": "IPOPT iteration cap"})
    no_options: bool = field(
        default=False, metadata={"help": "skip the §10 option rows (symmetric wall, bound M, adaptive μ)"}
    )
    sqp_n: int = field(default=20, metadata={"help": "sqpmethod (L-BFGS) on the first sqp_n instances"})

    def __post_init__(self) -> None:
        if self.n < 1 or self.sqp_n < 0:
            raise ValueError(f"mpcc needs n >= 1 and sqp_n >= 0, got n={self.n}, sqp_n={self.sqp_n}")


@dataclass(frozen=True)
class Outcome:
    """One (method, instance) result, judged."""

    seed: int
    result: SolveResult
    verified: bool
    kinds: tuple[str, ...]
    flagged_modes: tuple[str, ...] = ()  # modes of the books verify flagged, e.g. "KL on neighbour"
    cost: float = float("nan")  # px², true squared displacement of the stored books


def _mode_name(solver: MPCCSolver, inst: Instance, res: SolveResult, book: int) -> str:
    """The solved mode of one book, with what a leaning book leans on."""
    if res.binaries is None:
        return "?"
    lay = solver.model_for(inst).layout
    mode = max(lay.modes(book), key=lambda m: res.binaries[lay.z(book, m) - lay.z_start])
    if book == lay.in_hand:
        return f"in-hand {mode}"
    if mode in ("KL", "KR"):
        wall = (mode == "KL" and book == 0) or (mode == "KR" and book == inst.n_books - 1)
        return f"{mode} on {'wall' if wall else 'neighbour'}"
    return mode


def _solve(solver: MPCCSolver, seed: int, inst: Instance, guess: str) -> Outcome:
    res = solver.solve(inst, guess)
    placement = res.placement if res.found else res.extras.get("last_placement")
    if placement is not None and np.all(np.isfinite(placement)):
        verdict = verify(inst, placement)
        flagged = sorted({b for v in verdict.violations for b in v.books})
        modes = tuple(sorted({_mode_name(solver, inst, res, b) for b in flagged}))
        return Outcome(seed, res, verdict.success, tuple(sorted(verdict.kinds())), modes, verdict.cost)
    return Outcome(seed, res, False, ("no_placement",))


def _summary(method: str, outs: list[Outcome]) -> list[Row]:
    n = len(outs)
    claimed = [o for o in outs if o.result.found]
    verified = [o for o in claimed if o.verified]
    t_all = [o.result.wall_time * 1e3 for o in outs]
    t_ok = [o.result.wall_time * 1e3 for o in verified]
    viol = [o.result.max_violation for o in claimed if o.result.max_violation is not None]
    rejected = [o for o in claimed if not o.verified]
    p = {"method": method}
    rows = [
        share("verified", len(verified), n, **p),
        share("claimed", len(claimed), n, **p),
        Row("median_all", float(np.median(t_all)), "ms", p),
        Row("median_verified", float(np.median(t_ok)) if t_ok else None, "ms", p),
        Row("mean_verified", float(np.mean(t_ok)) if t_ok else None, "ms", p),
        Row("max_verified", float(np.max(t_ok)) if t_ok else None, "ms", p),
        Row(
            "objective_verified",
            float(np.mean([o.result.objective for o in verified])) if verified else None,
            "",
            p,
        ),
        Row("cost_verified", float(np.mean([o.cost for o in verified])) if verified else None, "px²", p),
        Row("max_exact_violation_claimed", max(viol) if viol else None, "", p),
        Row("claimed_rejected", len(rejected), "", p),
        Row("unclaimed_verified", sum(1 for o in outs if not o.result.found and o.verified), "", p),
    ]
    worst: Counter[str] = Counter()
    for o in claimed:
        family = max(FAMILIES, key=lambda k, o=o: o.result.violations.get(k, 0.0))
        worst[family] += o.result.max_violation > 1e-6
    rows += [
        Row("rejected_by_kind", c, "", {**p, "kind": k})
        for k, c in Counter(k for o in rejected for k in o.kinds).most_common()
    ]
    rows += [
        Row("rejected_by_modes", c, "", {**p, "modes": k})
        for k, c in Counter(" + ".join(o.flagged_modes) for o in rejected).most_common()
    ]
    rows += [
        Row("status", c, "", {**p, "status": k})
        for k, c in Counter(o.result.status for o in outs).most_common()
    ]
    rows += [Row("worst_family_claimed", c, "", {**p, "family": k}) for k, c in worst.most_common() if c]
    return rows


def _warm_starts(solver: MPCCSolver, instances: list[Instance], outs: list[Outcome]) -> list[Row]:
    """IPOPT iterations cold (manual guess) against warm from the instance's own optimum."""
    cold, primal, dual, same, t_cold, t_dual = [], [], [], 0, [], []
    for o in outs:
        if not o.result.found:
            continue
        inst = instances[o.seed]
        w_primal = solver.solve(inst, o.result.x)  # primal only, cold IPOPT options
        w_dual = solver.solve(inst, o.result)  # primal-dual, warm_start_options
        cold.append(o.result.iterations)
        primal.append(w_primal.iterations)
        dual.append(w_dual.iterations)
        t_cold.append(o.result.wall_time * 1e3)
        t_dual.append(w_dual.wall_time * 1e3)
        n = inst.n_books  # the in-hand book has no objective term: only the stored books and f must agree
        if (
            w_dual.found
            and np.abs(w_dual.placement[:n] - o.result.placement[:n]).max() < 1e-3
            and abs(w_dual.objective - o.result.objective) < 1e-3
        ):
            same += 1
    if not cold:
        return []
    rows = []
    for start, its in (("cold manual guess", cold), ("warm primal x", primal), ("warm primal-dual", dual)):
        p = {"start": start}
        rows += [
            Row("iterations_median", float(np.median(its)), "", p),
            Row("iterations_mean", float(np.mean(its)), "", p),
            Row("iterations_max", float(np.max(its)), "", p),
        ]
    rows += [
        Row("warm_time_median", float(np.median(t_cold)), "ms", {"start": "cold manual guess"}),
        Row("warm_time_median", float(np.median(t_dual)), "ms", {"start": "warm primal-dual"}),
        share("warm_same_solution", same, len(cold), tolerance="1e-3 px and px²"),
    ]
    return rows


@suite("mpcc", Args)
def run(args: Args) -> list[Row]:
    """Per MPCC method (guess, model option, IPOPT option): verified, claimed, times, rejections."""
    settings = MPCCSettings(time_limit=args.time_limit, max_iter=args.max_iter)
    instances = [sample_instance(np.random.default_rng(seed)) for seed in range(args.n)]
    paper = MPCCSolver(settings)
    methods = [("zero", paper, "zero"), ("manual", paper, "manual"), ("theta (ours)", paper, "theta")]
    if not args.no_options:
        sym, bounds = ModelConfig(right_wall="symmetric"), ModelConfig(big_m_rule="bounds")
        both = ModelConfig(right_wall="symmetric", big_m_rule="bounds")
        adaptive = dataclasses.replace(settings, plugin_options={"ipopt.mu_strategy": "adaptive"})
        methods += [
            ("manual, symmetric wall", MPCCSolver(settings, sym), "manual"),
            ("manual, bound-derived M", MPCCSolver(settings, bounds), "manual"),
            ("manual, both options", MPCCSolver(settings, both), "manual"),
            ("manual, IPOPT mu_strategy adaptive", MPCCSolver(adaptive), "manual"),
        ]
    if args.sqp_n > 0:
        sqp = MPCCSettings(
            plugin="sqpmethod",
            max_iter=args.max_iter,
            time_limit=args.time_limit,
            plugin_options={"hessian_approximation": "limited-memory"},
        )
        methods.append(
            (f"manual, sqpmethod L-BFGS (first {min(args.sqp_n, args.n)})", MPCCSolver(sqp), "manual")
        )
    for _, solver, _ in methods:  # build every NLP before any timing
        solver.model_for(instances[0])
    outs: dict[str, list[Outcome]] = {name: [] for name, _, _ in methods}
    for seed, inst in enumerate(instances):
        for name, solver, guess in methods:
            if solver.settings.plugin == "sqpmethod" and seed >= args.sqp_n:
                continue  # slow when it fails (seconds per instance): a subset only
            outs[name].append(_solve(solver, seed, inst, guess))
    rows = [r for name, _, _ in methods for r in _summary(name, outs[name])]
    return rows + _warm_starts(paper, instances, outs["manual"])
