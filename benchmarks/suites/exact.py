"""The exact re-solve (solvers/exact.py) from three kinds of candidate, over a grid of its settings.

Instances: seeds 1 000 000 + i. Each is solved by the MPCC from the manual guess; the re-solve
then starts from (i) ``own_mpcc``: that MPCC solution x, where the MPCC found one; (ii)
``pinned_qp``: the pinned QP's point on the instance's own binaries, where the QP is feasible;
(iii) ``neighbour_mpcc``: the MPCC solution of the nearest other instance (Euclidean in Θ scaled
by its standard deviation; among the other test instances, or among ``--library`` training
instances, seeds 0+, when given). Every combination of the listed settings runs on the same
candidates. Rows: candidates, found (the resolver's claim), verified (``verify`` of the found
placement), found objectives worse than the MPCC's by more than 0.1 %, PIQP iterations, statuses,
and the wall time of ``ExactResolver.solve`` (median / p90 / max, after a warm-up solve that
builds the structure and the PIQP object); first the verify rates of the candidate points.

    python benchmarks/run.py exact --n 100
    python benchmarks/run.py exact --n 100 --normals mix vertices guess --lean contact face \\
        --max-iter none 30 --kkt sparse_ldlt_cond sparse_ldlt --bound-slack 1e-5 0
"""

from __future__ import annotations

import itertools
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from harness import Row, share, suite

from bookshelf_env import Instance, sample_instance, verify
from solvers.exact import ExactResolver, ExactResolveSettings
from solvers.mpcc import MPCCSolver
from solvers.pinned_qp import PinnedQP

Candidate = tuple[int, np.ndarray, float | None]  # (test instance, x, the MPCC's objective there)


@dataclass(frozen=True)
class Args:
    n: int = field(default=100, metadata={"help": "test instances (seeds 1 000 000 + i)"})
    library: int = field(default=0, metadata={"help": "neighbours from this many training instances"})
    normals: tuple[str, ...] = field(default=("mix",), metadata={"help": "ExactResolveSettings.normals"})
    lean: tuple[str, ...] = field(
        default=("contact",), metadata={"help": "ExactResolveSettings.lean_normals"}
    )
    max_iter: tuple[str, ...] = field(default=("none",), metadata={"help": "PIQP caps; 'none' = PIQP's own"})
    kkt: tuple[str, ...] = field(default=("sparse_ldlt_cond",), metadata={"help": "PIQP KKT solvers"})
    bound_slack: tuple[float, ...] = field(default=(1e-5,), metadata={"help": "bound slacks, px"})

    def __post_init__(self) -> None:
        if self.n < 2 or self.library < 0:
            raise ValueError(f"exact needs n >= 2 and library >= 0, got {self.n}, {self.library}")
        for cap in self.max_iter:
            if cap.lower() != "none" and not cap.isdigit():
                raise ValueError(f"exact --max-iter takes integers or 'none', got {cap!r}")


def candidates(n: int, library: int = 0) -> tuple[list[Instance], dict[str, list[Candidate]], list[Row]]:
    """Test instances, the candidates of each source, and the verify rates of the candidate points."""
    insts = [sample_instance(np.random.default_rng(1_000_000 + i)) for i in range(n)]
    mpcc, qp = MPCCSolver(), PinnedQP()
    solved = [mpcc.solve(inst, "manual") for inst in insts]
    bl = qp.binary_layout(insts[0])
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
    reference = [
        share("candidate_verified", mpcc_ok, n, source="mpcc (manual guess) placement"),
        share("mpcc_found", n_found, n),
        share("pinned_qp_feasible", len(sources["pinned_qp"]), n_found, on="own binaries"),
        share("candidate_verified", qp_ok, n_found, source="pinned QP point on own binaries"),
        Row(
            "library",
            library,
            "instances",
            {"neighbours": "training seeds 0+" if library else "leave one out"},
        ),
    ]
    return insts, sources, reference


def resolve_all(
    insts: list[Instance], cands: list[Candidate], settings: ExactResolveSettings, **params
) -> list[Row]:
    """Re-solve every candidate with ``settings``: counts, iterations, statuses and times."""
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
    n = len(cands)
    return [
        Row("candidates", n, "", params),
        share("found", found, n, **params),
        share("verified", verified, n, **params),
        Row("objective_worse_than_mpcc", worse, "", params),
        Row("median", float(np.median(t)), "ms", params),
        Row("p90", float(np.percentile(t, 90)), "ms", params),
        Row("max", float(np.max(t)), "ms", params),
        Row("max_iterations_found", int(max(iters)) if iters else None, "", params),
        *(Row("status", c, "", {**params, "status": s}) for s, c in statuses.items()),
    ]


@suite("exact", Args)
def run(args: Args) -> list[Row]:
    """Per candidate source and settings: found, verified, worse objectives, times of the re-solve."""
    insts, sources, rows = candidates(args.n, args.library)
    caps = [None if c.lower() == "none" else int(c) for c in args.max_iter]
    for normals, lean, cap, kkt, slack in itertools.product(
        args.normals, args.lean, caps, args.kkt, args.bound_slack
    ):
        settings = ExactResolveSettings(
            normals=normals, lean_normals=lean, max_iter=cap, kkt_solver=kkt, bound_slack=slack
        )
        for name, cands in sources.items():
            p = {
                "source": name,
                "normals": normals,
                "lean": lean,
                "max_iter": cap or "PIQP's",
                "kkt": kkt,
                "bound_slack": slack,
            }
            rows += resolve_all(insts, cands, settings, **p)
    return rows
