"""The full MIQP (SCIP) beside the MPCC, with the exact MIBLP as a global reference (issue 4).

Also the pinned QP's self-consistency and the labels it gets from the MPCC.

Per test instance (seeds 1 000 000 + seed + i, or ``--seeds``): the MPCC from the manual guess;
the MIQP (``StartedMIQP``, the composition the miqp_full policy uses) started from ``--warm``
(the MPCC's binaries completed by the pinned QP, by default) and, on the first ``--cold``
instances, from nothing; verify of the MIQP's placement raw and after the exact polish (modes
fixed); the pinned QP on the MIQP's own binaries (self-consistency) and on the MPCC's mapped
binaries (the label comparison); on the first ``--exact`` instances the exact MIBLP in SCIP
(primal, dual bound, gap). One JSON line per instance goes to ``--records/rows.jsonl``; the rows
summarise them. The historical output is benchmarks/miqp_results.md.

    python benchmarks/run.py miqp --n 50 --time-limit 60 --cold 5 --exact 5
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookplace.policies.composites import StartedMIQP
from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance, verify
from solvers.miqp import MIQPSettings, MIQPSolver, solve_exact_miblp
from solvers.mpcc import MPCCSolver
from solvers.pinned_qp import PinnedQP
from solvers.polish import ExactPolisher


@dataclass(frozen=True)
class Args:
    n: int = field(default=50, metadata={"help": "test instances"})
    n_books: int = field(default=3, metadata={"help": "stored books N"})
    seed: int = field(default=0, metadata={"help": "first test seed is 1 000 000 + seed"})
    time_limit: float = field(default=60.0, metadata={"help": "s per MIQP solve"})
    cold: int = field(default=5, metadata={"help": "also solve the first k instances without a start"})
    exact: int = field(default=5, metadata={"help": "exact MIBLP on the first k instances"})
    exact_time_limit: float = field(default=120.0, metadata={"help": "s per exact MIBLP solve"})
    warm: str = field(default="mpcc", metadata={"help": "start of the main MIQP: mpcc, guess or none"})
    seeds: tuple[int, ...] = field(default=(), metadata={"help": "test seeds instead of --n / --seed"})
    records: Path = field(default=Path("runs/bench/miqp"), metadata={"help": "folder of rows.jsonl"})

    def __post_init__(self) -> None:
        if self.warm not in ("mpcc", "guess", "none"):
            raise ValueError(f"miqp --warm must be mpcc, guess or none, got {self.warm!r}")
        if self.n < 1 or min(self.cold, self.exact) < 0:
            raise ValueError(
                f"miqp needs n >= 1 and cold, exact >= 0, got {self.n}, {self.cold}, {self.exact}"
            )


def _verdict(instance, placement) -> dict:
    if placement is None:
        return {"success": False, "kinds": ["not_found"]}
    v = verify(instance, placement)
    return {"success": bool(v.success), "feasible": bool(v.feasible), "kinds": sorted(v.kinds())}


def run_instance(seed: int, args: Args, solvers: dict, do_cold: bool, do_exact: bool) -> dict:
    """Every measurement on one test instance, as a JSON-safe dict."""
    mpcc, pinned, polisher = solvers["mpcc"], solvers["pinned"], solvers["polisher"]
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
    if m.x is not None:
        q = pinned.solve(inst, layout.encode(m.x))
        row["pinned_mpcc_label"] = {"found": q.found, "objective": q.objective, "time": q.wall_time}
    for name, on in (("miqp_warm", True), ("miqp_cold", do_cold)):
        if not on:
            continue
        r = solvers[name].solve(inst, "manual")
        rec = {
            "found": r.found, "status": r.status, "objective": r.objective, "time": r.wall_time,
            "gap": r.extras.get("gap"), "max_violation": r.max_violation,
            "verify_raw": _verdict(inst, r.placement),
        }  # fmt: skip
        if r.found:
            p = polisher.polish(inst, r.x)
            rec["polish"] = {
                "found": p.found,
                "objective": p.objective,
                "time": p.wall_time,
                "verify": _verdict(inst, p.placement),
            }
            q = pinned.solve(inst, r.binaries)
            diff = None if q.objective is None else q.objective - r.objective
            rec["pinned_own"] = {"found": q.found, "objective": q.objective, "objective_diff": diff}
        row[name] = rec
    if do_exact:
        settings = MIQPSettings(time_limit=args.exact_time_limit, gap=1e-4)
        e = solve_exact_miblp(inst, settings, start=m.x if m.found else None)
        row["exact"] = {
            "found": e.found, "status": e.status, "primal": e.extras["primal_bound"],
            "dual": e.extras["dual_bound"], "gap": e.extras["gap"], "time": e.wall_time,
            "verify": _verdict(inst, e.placement),
        }  # fmt: skip
    return row


def _q(values, p) -> float | None:
    v = [x for x in values if x is not None and np.isfinite(x)]
    return float(np.percentile(v, p)) if v else None


def summarize(rows: list[dict]) -> list[Row]:
    """The rows of the per-instance records."""
    n = len(rows)
    out = []
    mp = [r["mpcc"] for r in rows]
    p = {"method": "mpcc manual (IPOPT)"}
    out += [
        share("solved", sum(x["found"] for x in mp), n, **p),
        Row("median_time", _q([x["time"] for x in mp], 50) * 1e3, "ms", p),
        Row("max_time", max(x["time"] for x in mp) * 1e3, "ms", p),
        Row(
            "objective_mean",
            float(np.mean([x["objective"] for x in mp if x["found"]]))
            if any(x["found"] for x in mp)
            else None,
            "",
            p,
        ),
        share("verified_raw", sum(x["verify"]["success"] for x in mp), n, **p),
    ]
    for name, label in (("miqp_warm", "miqp (SCIP), main start"), ("miqp_cold", "miqp (SCIP), no start")):
        rs = [r[name] for r in rows if name in r]
        if not rs:
            continue
        found = [x for x in rs if x["found"]]
        p = {"method": label}
        out += [
            share("solved", len(found), len(rs), **p),
            Row("median_time", _q([x["time"] for x in rs], 50), "s", p),
            Row("max_time", max(x["time"] for x in rs), "s", p),
            Row("objective_mean", float(np.mean([x["objective"] for x in found])) if found else None, "", p),
            share("verified_raw", sum(x["verify_raw"]["success"] for x in rs), len(rs), **p),
            share("verified_polished", sum(x["polish"]["verify"]["success"] for x in found), len(found), **p),
            Row("median_polish_time", _q([x["polish"]["time"] for x in found], 50), "s", p),
        ]
        out += [
            Row("status", c, "", {**p, "status": s})
            for s, c in Counter(x["status"] for x in rs).most_common()
        ]
        if found:
            own = [x["pinned_own"] for x in found]
            diffs = [abs(x["objective_diff"]) for x in own if x["objective_diff"] is not None]
            out += [
                share("pinned_qp_on_own_binaries_feasible", sum(x["found"] for x in own), len(own), **p),
                Row("pinned_qp_objective_diff_max", max(diffs) if diffs else None, "px²", p),
                Row("median_gap", _q([x["gap"] for x in found], 50), "", p),
                Row("exact_violation_median", _q([x["max_violation"] for x in found], 50), "px", p),
                Row("exact_violation_max", _q([x["max_violation"] for x in found], 100), "px", p),
            ]
            both = [
                (r["mpcc"]["objective"], r[name]["objective"])
                for r in rows
                if name in r and r[name]["found"] and r["mpcc"]["found"]
            ]
            if both:
                d = np.array([b - a for a, b in both])
                q = {**p, "instances": len(both), "what": "MIQP − MPCC objective where both found"}
                out += [
                    Row("objective_diff_median", float(np.median(d)), "px²", q),
                    Row("objective_diff_min", float(d.min()), "px²", q),
                ]
    lab = [r["pinned_mpcc_label"] for r in rows if "pinned_mpcc_label" in r]
    p = {"what": "pinned QP with MPCC-mapped binaries (the label)"}
    out += [
        share("label_feasible", sum(x["found"] for x in lab), n, **p),
        Row("label_median_time", _q([x["time"] for x in lab], 50), "s", p),
    ]
    for r in (r for r in rows if "exact" in r):
        e, p = r["exact"], {"seed": r["seed"], "status": r["exact"]["status"]}
        w = r.get("miqp_warm", {})
        out += [
            Row("exact_primal", e["primal"], "", p),
            Row("exact_dual_bound", e["dual"], "", p),
            Row("exact_gap", e["gap"], "", p),
            Row("exact_time", e["time"], "s", p),
            Row(
                "mpcc_minus_dual",
                r["mpcc"]["objective"] - e["dual"] if r["mpcc"]["found"] else None,
                "px²",
                p,
            ),
            Row(
                "polished_miqp_minus_dual",
                w["polish"]["objective"] - e["dual"] if w.get("polish", {}).get("found") else None,
                "px²",
                p,
            ),
        ]
    return out


@suite("miqp", Args)
def run(args: Args) -> list[Row]:
    """The MIQP started and cold, polished, its pinned-QP self-check, labels, and the exact MIBLP."""
    mpcc, pinned = MPCCSolver(), PinnedQP()
    miqp = MIQPSolver(MIQPSettings(time_limit=args.time_limit))
    solvers = {
        "mpcc": mpcc,
        "pinned": pinned,
        "polisher": ExactPolisher(),
        "miqp_warm": StartedMIQP(miqp, pinned, mpcc, start=args.warm),
        "miqp_cold": StartedMIQP(miqp, pinned, start="none"),
    }
    seeds = list(args.seeds) or [TEST_SEED_OFFSET + args.seed + i for i in range(args.n)]
    args.records.mkdir(parents=True, exist_ok=True)
    rows = []
    with open(args.records / "rows.jsonl", "w") as fh:
        for i, seed in enumerate(seeds):
            rows.append(run_instance(seed, args, solvers, i < args.cold, i < args.exact))
            fh.write(json.dumps(rows[-1], default=float) + "\n")
            fh.flush()
    return summarize(rows)
