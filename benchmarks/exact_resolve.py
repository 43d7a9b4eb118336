"""Benchmark: the exact re-solve (solvers/exact.py) from three kinds of candidate.

    python benchmarks/exact_resolve.py --n 100
    python benchmarks/exact_resolve.py --n 100 --normals mix,vertices,guess --lean contact,face \
        --max-iter none,30 --kkt sparse_ldlt_cond,sparse_ldlt --bound-slack 1e-5,0

Instances: seeds 1_000_000 + i. Each is solved by the MPCC from the manual guess; the re-solve
then starts from (i) ``own_mpcc``: that MPCC solution x, where the MPCC found one; (ii)
``pinned_qp``: the pinned QP's point on the instance's own binaries (``BinaryLayout.encode`` of
that x), where the QP is feasible; (iii) ``neighbour_mpcc``: the MPCC solution of the nearest
OTHER instance (Euclidean in Θ scaled by its standard deviation; among the other test instances,
or among ``--library`` training instances, seeds 0+, when given). Every combination of the listed
settings is run on the same candidates. Reported: candidates, found (the resolver's claim),
verified (``bookshelf_env.verify`` success of the found placement; rates are over all candidates),
found objectives worse than the MPCC's on the same instance by more than 0.1 %, statuses, PIQP
iterations, and the wall time of ``ExactResolver.solve`` (median / p90 / max, after a warm-up
solve that builds the structure and the PIQP object). For reference, the verify rate of the
candidate points themselves (the MPCC's and the pinned QP's placements) is printed first.
Writes summary.md and summary.json to ``--out``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import platform
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bookshelf_env import Instance, sample_instance, verify  # noqa: E402
from solvers.exact import ExactResolver, ExactResolveSettings  # noqa: E402
from solvers.mpcc import MPCCSolver  # noqa: E402
from solvers.pinned_qp import PinnedQP  # noqa: E402

Candidate = tuple[int, np.ndarray, float | None]  # (test instance, x, the MPCC's objective there)


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    except OSError:
        return "unknown"
    return out.stdout.strip() or "unknown"


def candidates(n: int, library: int = 0) -> tuple[list[Instance], dict[str, list[Candidate]], dict[str, str]]:
    """Test instances, the candidates of each source, and the reference verify rates."""
    insts = [sample_instance(np.random.default_rng(1_000_000 + i)) for i in range(n)]
    mpcc, qp = MPCCSolver(), PinnedQP()
    solved = [mpcc.solve(inst, "manual") for inst in insts]
    bl = qp.binary_layout(insts[0])  # the 130-bit layout
    sources: dict[str, list[Candidate]] = {"own_mpcc": [], "pinned_qp": [], "neighbour_mpcc": []}
    mpcc_ok = qp_ok = 0
    for i, (inst, r) in enumerate(zip(insts, solved, strict=True)):
        if not r.found:
            continue
        mpcc_ok += verify(inst, r.placement).success
        sources["own_mpcc"].append((i, r.x, r.objective))
        p = qp.solve(inst, bl.encode(r.x))
        if p.found:
            qp_ok += verify(inst, p.placement).success
            sources["pinned_qp"].append((i, p.x, r.objective))
    if library:
        lib = [sample_instance(np.random.default_rng(seed)) for seed in range(library)]
        lib_solved = [mpcc.solve(inst, "manual") for inst in lib]
        keep = [k for k, r in enumerate(lib_solved) if r.found]
        lib_theta, lib_x = np.array([lib[k].theta for k in keep]), [lib_solved[k].x for k in keep]
    else:
        keep = [k for k, r in enumerate(solved) if r.found]
        lib_theta, lib_x = np.array([insts[k].theta for k in keep]), [solved[k].x for k in keep]
    scale = lib_theta.std(axis=0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    for i, inst in enumerate(insts):
        dist = np.linalg.norm((lib_theta - inst.theta) / scale, axis=1)
        if not library:
            dist[np.array(keep) == i] = np.inf  # another instance, never itself
        ref = solved[i].objective if solved[i].found else None
        sources["neighbour_mpcc"].append((i, lib_x[int(np.argmin(dist))], ref))
    n_found = len(sources["own_mpcc"])
    reference = {
        "mpcc": f"MPCC (manual guess) found {n_found}/{n}, its placement verified {mpcc_ok}/{n}",
        "pinned_qp": f"pinned QP on the own binaries feasible {len(sources['pinned_qp'])}/{n_found}, "
        f"its raw point verified {qp_ok}/{n_found}",
        "library": f"neighbours from {library} training instances"
        if library
        else "neighbours: leave one out",
    }
    return insts, sources, reference


def run(insts: list[Instance], cands: list[Candidate], settings: ExactResolveSettings) -> dict:
    """Re-solve every candidate with ``settings``; counts and times."""
    resolver = ExactResolver(settings)
    if cands:
        resolver.solve(insts[cands[0][0]], cands[0][1])  # warm-up: structure and PIQP setup
    found = verified = worse = 0
    times, statuses, iters = [], Counter(), []
    for i, x, ref in cands:
        r = resolver.solve(insts[i], x)
        times.append(r.wall_time * 1e3)
        statuses[r.status] += 1
        if r.found:
            iters.append(r.iterations)
            found += 1
            verified += bool(verify(insts[i], r.placement).success)
            if ref is not None and r.objective > ref + 1e-3 * max(1.0, abs(ref)):
                worse += 1
    t = np.array(times) if times else np.array([np.nan])
    return {
        "candidates": len(cands),
        "found": found,
        "verified": verified,
        "objective_worse_than_mpcc": worse,
        "median_ms": float(np.median(t)),
        "p90_ms": float(np.percentile(t, 90)),
        "max_ms": float(np.max(t)),
        "max_iterations_found": int(max(iters)) if iters else None,
        "statuses": dict(statuses),
    }


def _list(text: str, cast=str) -> list:
    return [cast(v.strip()) for v in text.split(",") if v.strip()]


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100, help="test instances (seeds 1_000_000 + i)")
    ap.add_argument("--library", type=int, default=0, help="neighbours from this many training instances")
    ap.add_argument("--normals", default="mix", help="comma-separated ExactResolveSettings.normals")
    ap.add_argument("--lean", default="contact", help="comma-separated ExactResolveSettings.lean_normals")
    ap.add_argument("--max-iter", default="none", help="comma-separated PIQP caps; 'none' = PIQP's own")
    ap.add_argument("--kkt", default="sparse_ldlt_cond", help="comma-separated PIQP KKT solvers")
    ap.add_argument("--bound-slack", default="1e-5", help="comma-separated bound slacks, px")
    ap.add_argument("--out", default="runs/bench/exact_resolve")
    args = ap.parse_args(argv)
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    insts, sources, reference = candidates(args.n, args.library)
    caps = [None if c.lower() == "none" else int(c) for c in _list(args.max_iter)]
    grid = list(
        itertools.product(
            _list(args.normals), _list(args.lean), caps, _list(args.kkt), _list(args.bound_slack, float)
        )
    )
    command = " ".join(argv if argv is not None else sys.argv[1:])
    lines = [
        f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}",
        f"date: {started}; commit: {_git_commit()}",
        f"command: python benchmarks/exact_resolve.py {command}",
        "",
        *(f"- {v}" for v in reference.values()),
        "",
        "| source | normals | lean | max_iter | kkt | bound slack px | candidates | found | verified "
        "| obj worse than MPCC | median ms | p90 ms | max ms | max iters (found) | statuses |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary: dict = {"reference": reference, "runs": {}}
    for normals, lean, cap, kkt, slack in grid:
        settings = ExactResolveSettings(
            normals=normals, lean_normals=lean, max_iter=cap, kkt_solver=kkt, bound_slack=slack
        )
        for name, cands in sources.items():
            res = run(insts, cands, settings)
            summary["runs"][f"{name}/{normals}/{lean}/{cap}/{kkt}/{slack:g}"] = res
            n = max(res["candidates"], 1)
            lines.append(
                f"| {name} | {normals} | {lean} | {cap or 'PIQP (250)'} | {kkt} | {slack:g} | "
                f"{res['candidates']} | {res['found']} ({100 * res['found'] / n:.1f} %) | "
                f"{res['verified']} ({100 * res['verified'] / n:.1f} %) | "
                f"{res['objective_worse_than_mpcc']} | "
                f"{res['median_ms']:.2f} | {res['p90_ms']:.2f} | {res['max_ms']:.2f} | "
                f"{res['max_iterations_found']} | {res['statuses']} |"
            )
    text = "\n".join(lines)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.md").write_text(text + "\n")
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(text)
    return summary


if __name__ == "__main__":
    main()
