"""Benchmark: the full MIQP (SCIP) beside the MPCC, the pinned QP's self-consistency, labels, and a
global reference from the exact MIBLP.

    python benchmarks/miqp.py --n 50 --time-limit 60 --cold 5 --exact 5 --out runs/bench/miqp

Per test instance (seeds 1_000_000 + i): the MPCC from the manual guess; the MIQP started from the
MPCC's binaries (completed by the pinned QP) and, on the first ``--cold`` instances, from nothing;
verify on the MIQP's placement raw and after the exact polish (modes fixed); the pinned QP on the
MIQP's own binaries (self-consistency) and on the MPCC's mapped binaries (the label comparison);
on the first ``--exact`` instances the exact MIBLP in SCIP (primal, dual bound, gap). Writes one
JSON line per instance and prints a markdown summary.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bookplace.policies.composites import StartedMIQP  # noqa: E402
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, verify  # noqa: E402
from solvers.miqp import MIQPSettings, MIQPSolver, solve_exact_miblp  # noqa: E402
from solvers.mpcc import MPCCSolver  # noqa: E402
from solvers.pinned_qp import PinnedQP  # noqa: E402
from solvers.polish import ExactPolisher  # noqa: E402


def _verdict(instance, placement) -> dict:
    if placement is None:
        return {"success": False, "kinds": ["not_found"]}
    v = verify(instance, placement)
    return {"success": bool(v.success), "feasible": bool(v.feasible), "kinds": sorted(v.kinds())}


def run_instance(seed: int, args, mpcc, miqp_warm, miqp_cold, pinned, polisher, do_cold, do_exact) -> dict:
    inst = sample_instance(np.random.default_rng(seed), GeneratorConfig(n_books=args.n_books))
    row: dict = {"seed": seed}
    layout = pinned.binary_layout(inst)
    m = mpcc.solve(inst, "manual")
    row["mpcc"] = {
        "found": m.found,
        "objective": m.objective,
        "time": m.wall_time,
        "verify": _verdict(inst, m.placement),
    }
    mpcc_bits = layout.encode(m.x) if m.x is not None else None
    if mpcc_bits is not None:
        q = pinned.solve(inst, mpcc_bits)
        row["pinned_mpcc_label"] = {"found": q.found, "objective": q.objective, "time": q.wall_time}
    solved = {}
    for name, solver, on in (("miqp_warm", miqp_warm, True), ("miqp_cold", miqp_cold, do_cold)):
        if not on:
            continue
        r = solver.solve(inst, "manual")
        solved[name] = r
        rec = {
            "found": r.found,
            "status": r.status,
            "objective": r.objective,
            "time": r.wall_time,
            "solver_time": r.solver_time,
            "gap": r.extras.get("gap"),
            "dual_bound": r.extras.get("dual_bound"),
            "start": r.extras.get("start"),
            "max_violation": r.max_violation,
            "verify_raw": _verdict(inst, r.placement),
        }
        if r.found:
            p = polisher.polish(inst, r.x)
            rec["polish"] = {
                "found": p.found,
                "objective": p.objective,
                "time": p.wall_time,
                "verify": _verdict(inst, p.placement),
            }
            q = pinned.solve(inst, r.binaries)
            rec["pinned_own"] = {
                "found": q.found,
                "objective": q.objective,
                "time": q.wall_time,
                "objective_diff": None if q.objective is None else q.objective - r.objective,
            }
        row[name] = rec
    if do_exact:
        start = m.x if m.found else None
        e = solve_exact_miblp(inst, MIQPSettings(time_limit=args.exact_time_limit, gap=1e-4), start=start)
        row["exact"] = {
            "found": e.found,
            "status": e.status,
            "primal": e.extras["primal_bound"],
            "dual": e.extras["dual_bound"],
            "gap": e.extras["gap"],
            "time": e.wall_time,
            "verify": _verdict(inst, e.placement),
        }
    return row


def _q(values, p):
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.percentile(v, p)) if v else float("nan")


def summarize(rows: list[dict]) -> str:
    out = []
    n = len(rows)

    def frac(xs):
        xs = list(xs)
        return f"{sum(xs)}/{len(xs)}" if xs else "0/0"

    out.append(f"instances: {n} (seeds {rows[0]['seed']}..{rows[-1]['seed']})\n")
    out.append("| method | solved | median time | max time | mean objective | verify raw | verify polished |")
    out.append("|---|---|---|---|---|---|---|")
    mp = [r["mpcc"] for r in rows]
    out.append(
        f"| MPCC manual (IPOPT) | {frac(x['found'] for x in mp)} | "
        f"{_q([x['time'] for x in mp], 50) * 1e3:.0f} ms | {max(x['time'] for x in mp) * 1e3:.0f} ms | "
        f"{np.mean([x['objective'] for x in mp if x['found']]):.1f} | "
        f"{frac(x['verify']['success'] for x in mp)} | – |"
    )
    labels = (("miqp_warm", "MIQP, SCIP, main start (--warm)"), ("miqp_cold", "MIQP, SCIP, no start"))
    for name, label in labels:
        rs = [r[name] for r in rows if name in r]
        if not rs:
            continue
        found = [x for x in rs if x["found"]]
        pol = [x["polish"]["verify"]["success"] for x in found if "polish" in x]
        out.append(
            f"| {label} | {frac(x['found'] for x in rs)} | {_q([x['time'] for x in rs], 50):.2f} s | "
            f"{max(x['time'] for x in rs):.2f} s | "
            f"{np.mean([x['objective'] for x in found]) if found else float('nan'):.1f} | "
            f"{frac(x['verify_raw']['success'] for x in rs)} | {frac(pol)} |"
        )
    out.append("")
    for name in ("miqp_warm", "miqp_cold"):
        rs = [r[name] for r in rows if name in r and r[name]["found"]]
        if not rs:
            continue
        own = [x["pinned_own"] for x in rs]
        diffs = [abs(x["objective_diff"]) for x in own if x["objective_diff"] is not None]
        statuses = {}
        for x in [r[name] for r in rows if name in r]:
            statuses[x["status"]] = statuses.get(x["status"], 0) + 1
        out.append(
            f"- {name}: statuses {statuses}; pinned QP on its own binaries feasible "
            f"{frac(x['found'] for x in own)}, "
            f"|objective − MIQP objective| max {max(diffs) if diffs else float('nan'):.2e}; "
            f"median gap {_q([x['gap'] for x in rs], 50):.2e}; max violation of exact rows (McCormick point) "
            f"median {_q([x['max_violation'] for x in rs], 50):.2f}, "
            f"max {_q([x['max_violation'] for x in rs], 100):.2f}"
        )
        both = [
            (r["mpcc"]["objective"], r[name]["objective"])
            for r in rows
            if name in r and r[name]["found"] and r["mpcc"]["found"]
        ]
        if both:
            d = np.array([b - a for a, b in both])
            out.append(
                f"  MIQP − MPCC objective on {len(both)} both-found: median {np.median(d):.1f}, "
                f"min {d.min():.1f}, max {d.max():.1f} px²"
            )
    lab = [r["pinned_mpcc_label"] for r in rows if "pinned_mpcc_label" in r]
    out.append(
        f"- labels: pinned QP feasible with MPCC-mapped binaries {frac(x['found'] for x in lab)} "
        f"(median {_q([x['time'] for x in lab], 50) * 1e3:.1f} ms); with MIQP binaries "
        f"{frac(r['miqp_warm']['pinned_own']['found'] for r in rows if r.get('miqp_warm', {}).get('found'))}"
    )
    ex = [r for r in rows if "exact" in r]
    if ex:
        out.append("\nExact MIBLP (SCIP, nonconvex, global):\n")
        out.append(
            "| seed | status | primal | dual bound | gap | time | MPCC − dual | MIQP(polished) − dual |"
        )
        out.append("|---|---|---|---|---|---|---|---|")
        for r in ex:
            e = r["exact"]
            mg = r["mpcc"]["objective"] - e["dual"] if r["mpcc"]["found"] else float("nan")
            w = r.get("miqp_warm", {})
            pg = w["polish"]["objective"] - e["dual"] if w.get("polish", {}).get("found") else float("nan")
            out.append(
                f"| {r['seed']} | {e['status']} | {e['primal']:.1f} | {e['dual']:.1f} | {e['gap']:.2e} | "
                f"{e['time']:.1f} s | {mg:.1f} | {pg:.1f} |"
            )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--n-books", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0, help="first test seed is 1_000_000 + seed")
    ap.add_argument("--time-limit", type=float, default=60.0, help="s per MIQP solve")
    ap.add_argument("--cold", type=int, default=5, help="also solve the first k instances without a start")
    ap.add_argument("--exact", type=int, default=5, help="exact MIBLP on the first k instances")
    ap.add_argument("--exact-time-limit", type=float, default=120.0)
    ap.add_argument(
        "--warm", default="mpcc", help="start of the main MIQP run: mpcc, guess (the before-scene) or none"
    )
    ap.add_argument("--seeds", default="", help="comma-separated test seeds instead of --n / --seed")
    ap.add_argument("--out", default="runs/bench/miqp")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    mpcc, pinned, polisher = MPCCSolver(), PinnedQP(), ExactPolisher()
    miqp = MIQPSolver(MIQPSettings(time_limit=args.time_limit))
    warm = StartedMIQP(miqp, pinned, mpcc, start=args.warm)  # the composition the miqp_full policy uses
    cold = StartedMIQP(miqp, pinned, start="none")
    rows = []
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    with open(out / "rows.jsonl", "w") as fh:
        seeds = (
            [int(x) for x in args.seeds.split(",")]
            if args.seeds
            else [TEST_SEED_OFFSET + args.seed + i for i in range(args.n)]
        )
        args.n = len(seeds)
        for i, seed in enumerate(seeds):
            row = run_instance(seed, args, mpcc, warm, cold, pinned, polisher, i < args.cold, i < args.exact)
            rows.append(row)
            fh.write(json.dumps(row, default=float) + "\n")
            fh.flush()
            print(
                f"[{i + 1}/{args.n}] seed {seed}: mpcc {row['mpcc']['found']} "
                f"miqp {row['miqp_warm']['status']} {row['miqp_warm']['time']:.1f}s",
                file=sys.stderr,
                flush=True,
            )
    text = (
        f"machine: {platform.processor() or platform.machine()}, {platform.node()}, "
        f"python {platform.python_version()}\n"
        f"date: {started}\ncommand: python {' '.join(sys.argv)}\n\n" + summarize(rows)
    )
    (out / "summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
