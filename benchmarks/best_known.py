"""SCIP's exact MIBLP with a long limit, where it can move the best-known cost (issue 18).

    python benchmarks/best_known.py --refs runs/full400 runs/physics/paper runs/curves_best \\
        --n 30 --time-limit 120 --out runs/best_known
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
resumes; the table it prints says, per instance, how far the best known is from SCIP's certified
lower bound and whether SCIP found a better verified placement.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout before an installed copy

METHOD = "scip_exact_miblp"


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--refs", type=Path, nargs="+", required=True, help="evaluate.py --out folders")
    ap.add_argument("--n", type=int, default=30, help="instances to run SCIP on")
    ap.add_argument("--n-test", type=int, default=400)
    ap.add_argument("--n-books", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=120.0, help="SCIP seconds per instance")
    ap.add_argument("--moves", type=float, default=1.0, help="px²: a costlier best known moves a book")
    ap.add_argument("--feastol", type=float, default=2e-5, help="SCIP's numerics/feastol (its default: 1e-6)")
    ap.add_argument("--out", type=Path, default=Path("runs/best_known"))
    a = ap.parse_args()
    if a.n < 1 or a.time_limit <= 0:
        ap.error("--n must be >= 1 and --time-limit > 0")

    import bookplace.evaluation as evaluate
    from bookplace.evaluation import tables as report
    from bookshelf_env.verify import Tolerances
    from solvers.miqp import MIQPSettings, solve_exact_miblp

    args = evaluate.EvalConfig(n_test=a.n_test, n_books=a.n_books)
    tests = evaluate.test_set(args)
    wanted = [{"n_books": a.n_books, "seed": s, "theta": inst.theta.tolist()} for s, inst in tests]
    try:
        refs = evaluate.reference_records(tuple(a.refs), wanted)  # judged by v0's verifier, as SCIP's are
    except evaluate.InputError as e:
        raise SystemExit(str(e)) from None
    best = {seed: f for (_, seed), f in report.best_known(refs, n_books=a.n_books).items()}
    costs: dict[int, float] = {}
    placements: dict[int, list] = {}
    for r in refs:  # the cost and placement of the best-known record of each seed
        if r["verified_success"] and r.get("objective") is not None and r["objective"] <= best[r["seed"]]:
            costs[r["seed"]], placements[r["seed"]] = float(r["cost"]), r["placement"]
    seeds = select(tests, best, costs, a.n, a.moves)
    print(
        f"{len(refs)} reference records; {sum(c > a.moves for c in costs.values())} of {len(best)} "
        f"best knowns move a book; SCIP on {len(seeds)}"
    )

    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / "results.jsonl"
    done = {r["seed"]: r for r in evaluate.load_done(path).values()}
    todo = [s for s in seeds if s not in done]
    by_seed = dict(tests)
    if todo:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(1) as pool:
            starts = pool.apply(_starts, ([(s, by_seed[s].to_dict(), placements.get(s)) for s in todo],))
    tolerances = Tolerances.preset("v0")
    settings = MIQPSettings(
        time_limit=a.time_limit, gap=1e-4, threads=1, scip_params={"numerics/feastol": a.feastol}
    )
    for k, seed in enumerate(todo, 1):
        inst = by_seed[seed]
        kind, x0 = starts[seed] or (None, None)
        res = solve_exact_miblp(inst, settings, start=None if x0 is None else np.asarray(x0))
        rec = evaluate.record(METHOD, 0, seed, inst, res, "SCIP", tolerances)
        rec.update(
            model="paper",
            env="BookPlace-v0",
            identity=f"scip{a.time_limit:g}",
            primal_bound=res.extras["primal_bound"],
            dual_bound=res.extras["dual_bound"],
            scip_gap=res.extras["gap"],
            start=kind,
            start_accepted=res.extras.get("start_accepted"),
            best_known_before=best[seed],
        )
        with path.open("a") as f:  # a torn last line is dropped on resume (evaluate.load_done)
            f.write(json.dumps(rec) + "\n")
        done[seed] = rec
        print(
            f"[{k}/{len(todo)}] seed {seed}: {res.status}, primal {res.extras['primal_bound']:.1f}, "
            f"dual {res.extras['dual_bound']:.1f}, verified {rec['verified_success']}",
            flush=True,
        )
    print(table([done[s] for s in seeds if s in done]))


def table(rows: list[dict]) -> str:
    """Markdown: per instance, the best known before, SCIP's primal (and whether verify accepts it),
    its dual bound, and the best known's gap to that bound, (f* − dual) / |dual|.

    A negative gap is a verified placement cheaper than SCIP's certified lower bound on the exact
    model: verify's tolerances (overlap, penetration) admit placements the exact rows do not."""
    lines = [
        "| seed | best known (refs) | SCIP status | SCIP primal (verified) | dual bound "
        "| best known − dual bound | improved by |",
        "|---|---|---|---|---|---|---|",
    ]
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
        shown = (
            f"{r['primal_bound']:.1f} ({'yes' if r['verified_success'] else 'no'})"
            if r["solver_success"]
            else "–"
        )
        lines.append(
            f"| {r['seed']} | {f0:.1f} | {r['solver_status']} | {shown} | {dual:.1f} | "
            f"{f - dual:+.1f} px² ({100 * gap:+.2f} %) | {gain:.1f} |"
        )
    if not rows:
        return "no instances"
    g = np.array(gaps, dtype=float)
    closed = sum(r["scip_gap"] <= 1e-4 for r in rows)
    lines += [
        "",
        f"{len(rows)} instances: SCIP closed its own gap (≤ 0.01 %) on {closed}; it improved the best known "
        f"on {better} (by > 1 px², verified); the best known's gap to SCIP's lower bound: median "
        f"{100 * np.nanmedian(g):+.2f} %, max {100 * np.nanmax(g):+.2f} %; below the bound (verify's "
        f"tolerance) on {below}",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
