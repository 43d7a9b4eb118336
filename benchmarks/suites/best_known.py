"""SCIP's exact MIBLP with a long limit, where it can move the best-known cost (issue 18).

    python benchmarks/run.py best_known --refs runs/full400 runs/physics/paper runs/curves_best \\
        --n 30 --time-limit 120 --records runs/best_known
    python evaluate.py ... --reference runs/best_known ...    # its verified objectives count

The best known objective of a test instance is the lowest verified objective over every method
in ``--refs`` (:func:`bookplace.evaluation.tables.best_known`). Where that placement moves no stored book the
exact MIBLP certifies it in a fraction of a second, so SCIP runs only on the instances whose best
known moves something (cost > ``--moves`` px²), ``--n`` of them evenly spaced in seed order.

Each one is started from the lower of two model vectors: the exact re-solve from the best-known
placement (which completes it into the model's variables) and ``best_of_starts``'s solution; both
are computed in a child process, as SCIP and casadi's IPOPT are not mixed in one process
(solvers/miqp.py). SCIP gets ``--time-limit`` s of one thread, with its feasibility tolerance at
``--feastol`` (2e-5: the starts meet their rows to 1e-5 px, and SCIP's default 1e-6 drops them).

It writes evaluate.py result records (method ``scip_exact_miblp``, success by ``verify``) with
SCIP's primal, dual bound and gap beside them, one line per instance as it goes, so a rerun
resumes; its rows say, per instance, how far the best known is from SCIP's certified
lower bound and whether SCIP found a better verified placement.
"""

from __future__ import annotations

import json
import multiprocessing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, suite

import bookplace.evaluation as evaluation
from bookplace.evaluation import tables
from bookshelf_env.verify import Tolerances
from solvers.miqp import MIQPSettings, solve_exact_miblp

METHOD = "scip_exact_miblp"


@dataclass(frozen=True)
class Args:
    refs: tuple[Path, ...] = field(default=(), metadata={"help": "evaluate.py --out folders (required)"})
    n: int = field(default=30, metadata={"help": "instances to run SCIP on"})
    n_test: int = field(default=400, metadata={"help": "test instances the references cover"})
    n_books: int = field(default=3, metadata={"help": "stored books N"})
    time_limit: float = field(default=120.0, metadata={"help": "SCIP seconds per instance"})
    moves: float = field(default=1.0, metadata={"help": "px²: a costlier best known moves a book"})
    feastol: float = field(default=2e-5, metadata={"help": "SCIP's numerics/feastol (its default: 1e-6)"})
    records: Path = field(default=Path("runs/best_known"), metadata={"help": "folder of results.jsonl"})

    def __post_init__(self) -> None:
        if not self.refs:
            raise ValueError("best_known needs --refs: one or more evaluate.py --out folders")
        if self.n < 1 or self.time_limit <= 0:
            raise ValueError(f"best_known needs n >= 1 and time_limit > 0, got {self.n}, {self.time_limit}")


def _starts(items: list[tuple[int, dict, list | None]]) -> dict[int, tuple[str, list[float]] | None]:
    """seed -> (where it came from, model x) of the lowest-objective start found, or None.

    Two starts: the exact re-solve (modes, rotations and normals fixed) from the best-known
    placement, which turns that placement into a full model vector; and ``best_of_starts``. Runs in
    a child process."""
    from bookplace.policies.best_of import ExactFromPlacement
    from bookplace.policies.pipelines import _exact
    from bookplace.policies.registry import make_policy
    from bookshelf_env.instance import Instance

    policy = make_policy("best_of_starts", n_books=Instance.from_dict(items[0][1]).n_books)
    resolve = ExactFromPlacement(_exact(max_iter=None))
    out = {}
    for seed, inst_dict, placement in items:
        inst = Instance.from_dict(inst_dict)
        found = []
        if placement is not None:
            found.append(("best known, exact re-solve", resolve.solve(inst, np.asarray(placement))))
        found.append(("best_of_starts", policy.solve(inst)))
        found = [(k, r) for k, r in found if r.found and r.x is not None]
        if not found:
            out[seed] = None
            continue
        kind, res = min(found, key=lambda kr: kr[1].objective)
        out[seed] = (kind, np.asarray(res.x, dtype=float).tolist())
    return out


def select(tests: list[tuple[int, object]], best: dict, costs: dict, n: int, moves: float) -> list[int]:
    """``n`` seeds evenly spaced among the test instances whose best-known placement moves a book."""
    moving = sorted(s for s, _ in tests if costs.get(s, np.inf) > moves and s in best)
    if len(moving) <= n:
        return moving
    return [moving[i] for i in np.linspace(0, len(moving) - 1, n).round().astype(int)]


@suite("best_known", Args)
def run(args: Args) -> list[Row]:
    """SCIP's exact MIBLP on the instances whose best known moves a book: bounds, gaps, improvements."""
    config = evaluation.EvalConfig(n_test=args.n_test, n_books=args.n_books)
    tests = evaluation.test_set(config)
    wanted = [{"n_books": args.n_books, "seed": s, "theta": inst.theta.tolist()} for s, inst in tests]
    try:
        refs = evaluation.reference_records(
            tuple(args.refs), wanted
        )  # judged by v0's verifier, as SCIP's are
    except evaluation.InputError as e:
        raise SystemExit(str(e)) from None
    best = {seed: f for (_, seed), f in tables.best_known(refs, n_books=args.n_books).items()}
    costs: dict[int, float] = {}
    placements: dict[int, list] = {}
    for r in refs:  # the cost and placement of the best-known record of each seed
        if r["verified_success"] and r.get("objective") is not None and r["objective"] <= best[r["seed"]]:
            costs[r["seed"]], placements[r["seed"]] = float(r["cost"]), r["placement"]
    seeds = select(tests, best, costs, args.n, args.moves)
    args.records.mkdir(parents=True, exist_ok=True)
    path = args.records / "results.jsonl"
    done = {r["seed"]: r for r in evaluation.load_done(path).values()}
    todo = [s for s in seeds if s not in done]
    by_seed = dict(tests)
    starts: dict = {}
    if todo:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(1) as pool:
            starts = pool.apply(_starts, ([(s, by_seed[s].to_dict(), placements.get(s)) for s in todo],))
    tolerances = Tolerances.preset("v0")
    settings = MIQPSettings(
        time_limit=args.time_limit, gap=1e-4, threads=1, scip_params={"numerics/feastol": args.feastol}
    )
    for seed in todo:
        inst = by_seed[seed]
        kind, x0 = starts[seed] or (None, None)
        res = solve_exact_miblp(inst, settings, start=None if x0 is None else np.asarray(x0))
        rec = evaluation.record(METHOD, 0, seed, inst, res, "SCIP", tolerances)
        rec.update(
            model="paper",
            env="BookPlace-v0",
            identity=f"scip{args.time_limit:g}",
            primal_bound=res.extras["primal_bound"],
            dual_bound=res.extras["dual_bound"],
            scip_gap=res.extras["gap"],
            start=kind,
            start_accepted=res.extras.get("start_accepted"),
            best_known_before=best[seed],
        )
        with path.open("a") as f:  # a torn last line is dropped on resume (evaluation.load_done)
            f.write(json.dumps(rec) + "\n")
        done[seed] = rec
    moving = sum(c > args.moves for c in costs.values())
    head = [
        Row("reference_records", len(refs), ""),
        Row("best_known_moves_a_book", moving, "instances", {"of": len(best), "moves_px2": args.moves}),
        Row("scip_instances", len(seeds), ""),
    ]
    return head + table([done[s] for s in seeds if s in done])


def table(rows: list[dict]) -> list[Row]:
    """Per instance: the best known before, SCIP's primal (and whether verify accepts it), its dual
    bound, and the best known's gap to that bound, (f* − dual) / |dual|; then the summary.

    A negative gap is a verified placement cheaper than SCIP's certified lower bound on the exact
    model: verify's tolerances (overlap, penetration) admit placements the exact rows do not."""
    out: list[Row] = []
    gaps, better, below = [], 0, 0
    for r in rows:
        f0, dual = r["best_known_before"], r["dual_bound"]
        new = r["objective"] if r["verified_success"] else None
        f = min(f0, new) if new is not None else f0
        gap = (f - dual) / max(abs(dual), 1e-9) if np.isfinite(dual) else np.nan
        gaps.append(gap)
        below += gap < -1e-4
        gain = f0 - new if new is not None and new < f0 - 1.0 else 0.0
        better += gain > 0
        p = {"seed": r["seed"], "status": r["solver_status"]}
        out += [
            Row("best_known", f0, "", p),
            Row(
                "scip_primal",
                r["primal_bound"] if r["solver_success"] else None,
                "",
                {**p, "verified": bool(r["verified_success"])},
            ),
            Row("dual_bound", dual, "", p),
            Row("best_known_minus_dual", f - dual, "px²", p),
            Row("gap_to_dual", 100 * gap, "%", p),
            Row("improved_by", gain, "px²", p),
        ]
    if not rows:
        return out
    g = np.array(gaps, dtype=float)
    out += [
        Row(
            "scip_closed_gap",
            sum(r["scip_gap"] <= 1e-4 for r in rows),
            "instances",
            {"of": len(rows), "gap": 1e-4},
        ),
        Row("scip_improved_best_known", better, "instances", {"of": len(rows), "by_more_than_px2": 1.0}),
        Row("gap_to_dual_median", 100 * float(np.nanmedian(g)), "%"),
        Row("gap_to_dual_max", 100 * float(np.nanmax(g)), "%"),
        Row("below_dual_bound", below, "instances", {"why": "verify's tolerances"}),
    ]
    return out
