"""Benchmark: pinned-QP backends for speed and for correct infeasibility answers.

    python benchmarks/pinned_qp.py --n 50 --wrong 3 --repeat 3

Candidates: for each test instance (seeds 1_000_000 + i), its own label (the MPCC solution from the
manual guess mapped to modes and sections: mostly feasible) and the labels of ``--wrong`` other
instances (mostly infeasible), in the order a policy would try them. Every backend sees the same
candidates. Ground truth: a candidate is feasible if any backend returned a point that satisfies
the QP's rows within 1e-4 (checked here, not taken from the backend); a backend's "infeasible" on
such a candidate is a false infeasible, and its "solved" with a point that fails the check is a
false feasible. Time per trial is the wall clock of ``PinnedQP.solve`` (data update + solve +
check), p50 / p99 over trials, after one warm-up pass.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bookshelf_env import sample_instance  # noqa: E402
from solvers.mpcc import MPCCSolver  # noqa: E402
from solvers.pinned_qp import PinnedQP, PinnedQPSettings  # noqa: E402

BACKENDS = [
    ("piqp", "corners"),
    ("piqp", "envelope"),
    ("osqp", "corners"),
    ("osqp", "envelope"),
    ("qpsolvers:piqp", "corners"),
    ("qpsolvers:osqp", "corners"),
    ("qpsolvers:clarabel", "corners"),
    ("qpsolvers:clarabel", "envelope"),
    ("qpsolvers:daqp", "envelope"),
    ("qpsolvers:highs", "corners"),
    ("qpsolvers:highs", "envelope"),
]  # HiGHS (1 s limit per solve here): measured separately, it is slow


def knn_preview(data_dir: str, n: int, k: int) -> str:
    """Labels of the k nearest training rows (raw Θ distance) tried in order on test instances."""
    from bookshelf_env import verify
    from learners.dataset import load
    from solvers.polish import ExactPolisher

    data = load(data_dir)
    keep = data["pinned_found"]
    thetas, bins = data["theta"][keep], data["binaries"][keep]
    qp, polisher = PinnedQP(), ExactPolisher()
    solved, trials, times, raw, polished = 0, [], [], 0, 0
    for i in range(n):
        inst = sample_instance(np.random.default_rng(1_000_000 + i))
        order = np.argsort(np.linalg.norm(thetas - inst.theta, axis=1))[:k]
        wall = 0.0
        for t, idx in enumerate(order, start=1):
            r = qp.solve(inst, bins[idx])
            wall += r.wall_time
            if r.found:
                solved += 1
                trials.append(t)
                times.append(wall)
                raw += verify(inst, r.placement).success
                p = polisher.polish(inst, r.x)
                polished += bool(p.found and verify(inst, p.placement).success)
                break
    return (
        f"KNN preview ({len(thetas)} labelled rows of {data_dir}, top {k}, raw Θ distance, "
        f"{n} test instances): "
        f"QP-feasible {solved}/{n}, mean trials {np.mean(trials):.2f}, median QP time to first feasible "
        f"{np.median(times) * 1e3:.1f} ms (max {np.max(times) * 1e3:.1f} ms); verify success raw {raw}/{n}, "
        f"after polish {polished}/{n}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--wrong", type=int, default=3, help="other instances' labels per instance")
    ap.add_argument("--repeat", type=int, default=3, help="timed passes over all candidates")
    ap.add_argument("--backends", default="", help="comma-separated subset: backend or backend/form")
    ap.add_argument("--out", default="runs/bench/pinned_qp")
    ap.add_argument("--knn", default="", help="dataset directory: also run a KNN top-k preview on it")
    ap.add_argument("--knn-k", type=int, default=10)
    args = ap.parse_args()
    if args.knn:
        print(knn_preview(args.knn, args.n, args.knn_k))
        return
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    insts = [sample_instance(np.random.default_rng(1_000_000 + i)) for i in range(args.n)]
    mpcc = MPCCSolver()
    ref = PinnedQP()
    labels = []
    for inst in insts:
        r = mpcc.solve(inst, "manual")
        labels.append(ref.binary_layout(inst).encode(r.x) if r.x is not None else None)
    rng = np.random.default_rng(0)
    cands = []  # (instance index, label index)
    for i in range(args.n):
        if labels[i] is not None:
            cands.append((i, i))
        others = [j for j in range(args.n) if j != i and labels[j] is not None]
        cands += [(i, int(j)) for j in rng.choice(others, size=min(args.wrong, len(others)), replace=False)]
    chosen = BACKENDS
    if args.backends:
        want = set(args.backends.split(","))
        chosen = [b for b in BACKENDS if f"{b[0]}/{b[1]}" in want or b[0] in want]
    results = {}
    for backend, form in chosen:
        opts = {"time_limit": 1.0, "output_flag": False} if backend == "qpsolvers:highs" else {}
        qp = PinnedQP(PinnedQPSettings(backend=backend, product_form=form, backend_options=opts))
        claims, found, times = [], [], []
        for rep in range(args.repeat + 1):
            for i, j in cands:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    r = qp.solve(insts[i], labels[j])
                if rep == 0:
                    claims.append(r.status)
                    found.append(r.found)
                else:
                    times.append(r.wall_time)
        results[(backend, form)] = (claims, np.array(found), np.array(times).reshape(args.repeat, -1))
        print(
            f"{backend}/{form}: {np.mean(found):.2f} found, median {np.median(times) * 1e3:.2f} ms",
            file=sys.stderr,
            flush=True,
        )
    truth = np.any([v[1] for v in results.values()], axis=0)
    lines = [
        f"machine: {platform.processor() or platform.machine()}, {platform.node()}, "
        f"python {platform.python_version()}",
        f"date: {started}",
        f"command: python {' '.join(sys.argv)}",
        "",
        f"candidates: {len(cands)} on {args.n} instances ({int(truth.sum())} feasible, {int((~truth).sum())} "
        "infeasible by the ground truth above)",
        "",
        "| backend | form | median trial (feasible) | p99 (feasible) | median to detect infeasible "
        "| p99 infeasible "
        "| found / feasible | false infeasible | false feasible claims | other statuses |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = {}
    for (backend, form), (claims, found, times) in results.items():
        t = times.min(axis=0)  # best of the timed passes per trial
        tf, ti = t[truth] * 1e3, t[~truth] * 1e3
        solved_claim = np.array([c in ("solved", "optimal", "solved inaccurate") for c in claims])
        false_inf = int(np.sum(truth & ~found))
        false_feas = int(np.sum(~truth & solved_claim)) + int(np.sum(truth & solved_claim & ~found))
        other = {}
        for c, tr in zip(claims, truth, strict=True):
            if not tr and c not in ("primal_infeasible", "primal infeasible", "not found"):
                other[c] = other.get(c, 0) + 1
        lines.append(
            f"| {backend} | {form} | {np.median(tf):.2f} ms | {np.percentile(tf, 99):.2f} ms | "
            f"{np.median(ti) if len(ti) else float('nan'):.2f} ms | "
            f"{np.percentile(ti, 99) if len(ti) else float('nan'):.2f} ms | "
            f"{int(found.sum())}/{int(truth.sum())} | "
            f"{false_inf} | {false_feas} | {other or ''} |"
        )
        summary[f"{backend}/{form}"] = {
            "median_feasible_ms": float(np.median(tf)),
            "median_infeasible_ms": float(np.median(ti)) if len(ti) else None,
            "found": int(found.sum()),
            "false_infeasible": false_inf,
            "false_feasible": false_feas,
        }
    text = "\n".join(lines)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.md").write_text(text)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(text)


if __name__ == "__main__":
    main()
