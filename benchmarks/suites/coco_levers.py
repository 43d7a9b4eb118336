"""Levers of coco_miqp_exact, measured offline: every candidate of every source re-solved and verified.

    nice -n 10 python benchmarks/run.py coco_levers --sizes 100 1000 5000 --n-test 100 \\
        --cache runs/coco_levers

For each training size and each test instance (seeds TEST_SEED_OFFSET + i), every candidate of
every source (top ``k``) is solved once: a binary vector through the pinned QP (modes, θ, a
pinned; vertex cells free) and the exact re-solve, a stored continuous solution x through the
exact re-solve alone; its placement is judged by ``verify``. Sources:

- ``coco:<strategy>``: CoCo's top-k classes, each class proposing its first training vector;
- ``coco:<strategy>:near<m>``: CoCo's top classes, each proposing its ``m`` members nearest the
  query in standardised Θ (the distinct 66-bit vectors), class by class;
- ``cocox:<strategy>:near<m>``: the same members' stored continuous solutions x (exact re-solve only);
- ``cocobx:<strategy>:near<m>``: each such member's binary vector, then its stored x;
- a fourth part ``h<units>`` sets CoCo's hidden units (default ``--hidden``);
- ``knn_bits``, ``knn_x``: KNN's nearest neighbours' binary vectors / stored solutions (references).

Rules are then applied offline (a head of candidates solved before any is judged, taken cheapest
objective first, then the rest in order; the first that verifies wins, as
:class:`bookplace.SolverPolicy` does with ``rank_first``): the share of instances with no verified
candidate (where the MPCC step from the constructive placement answers, and where it fails the
constructive safety net), the mean verify cost over all instances with the safety stages' cost
where no candidate verified, candidates solved, and an estimate of the time (the sum of the
measured solves and verifies: on a loaded machine only the ratios mean anything). Candidates'
outcomes and fitted networks are cached under ``--cache``, so a rerun adds only what is missing.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from harness import Row, suite

from bookplace.policies.composites import Chained, FromConstructive
from bookplace.policies.pipelines import _exact, _mpcc
from bookshelf_env import TEST_SEED_OFFSET, sample_instance, verify
from learners.dataset import load
from learners.knn import KNNConfig, KNNProposer
from solvers.constructive import constructive_placement
from solvers.pinned_qp import PinnedQP, PinnedQPSettings

SOURCES = (
    "coco:modes_theta_a",
    "coco:all",
    "coco:modes",
    "coco:modes:near1",
    "coco:modes:near3",
    "cocox:modes:near3",
    "coco:modes_theta_a:near3",
    "knn_bits",
    "knn_x",
)


@dataclass(frozen=True)
class Args:
    sizes: tuple[int, ...] = field(default=(100, 1000, 5000), metadata={"help": "training sizes"})
    n_test: int = field(default=100, metadata={"help": "test instances (seeds TEST_SEED_OFFSET + i)"})
    k: int = field(default=20, metadata={"help": "candidates per source"})
    data: Path = field(default=Path("runs/data/n3_mpcc"), metadata={"help": "MPCC-labelled data"})
    cache: Path = field(default=Path("runs/coco_levers"), metadata={"help": "fitted networks and outcomes"})
    sources: tuple[str, ...] = field(
        default=SOURCES, metadata={"help": "candidate sources (see the docstring)"}
    )
    hidden: int = field(default=1000, metadata={"help": "CoCo hidden units"})

    def __post_init__(self) -> None:
        if self.n_test < 1 or self.k < 1 or min(self.sizes, default=0) < 1:
            raise ValueError(
                f"coco_levers needs n_test, k and sizes >= 1, got {self.n_test}, {self.k}, {self.sizes}"
            )
        for s in self.sources:
            head = s.split(":")[0]
            if head not in ("coco", "cocox", "cocobx", "knn_bits", "knn_x") or (
                head.startswith("coco") and len(s.split(":")) < 2
            ):
                raise ValueError(f"coco_levers: unknown source {s!r} (see the docstring)")


def _coco(strategy: str, size: int, train: Any, cache: Path, hidden: int) -> tuple[Any, float | None]:
    """The CoCo network of ``strategy`` on ``size`` rows, loaded from the cache or fitted (seconds)."""
    from learners.coco import CoCoConfig, CoCoProposer

    path = cache / "learners" / f"coco_{strategy}_h{hidden}_{size}"
    if (path / "meta.json").exists():
        return CoCoProposer.load(path), None
    t0 = time.perf_counter()
    learner = CoCoProposer(CoCoConfig(hidden=hidden, strategy=strategy)).fit_to(path, train)
    return learner, time.perf_counter() - t0


class Members:
    """Training rows grouped by CoCo class: the members nearest a query, per class."""

    def __init__(self, coco: Any, train: Any) -> None:
        from bookshelf_env.geometry import n_books_from_theta
        from learners.coco import strategy_width

        bits = np.rint(train.binaries).astype(np.int8)
        width = strategy_width(coco.config.strategy, n_books_from_theta(train.theta.shape[1]), bits.shape[1])
        keys = coco.strategies_[:, :width]
        index = {k.tobytes(): i for i, k in enumerate(keys)}
        self.labels = np.array([index[b[:width].tobytes()] for b in bits])
        self.bits, self.x = bits, np.asarray(train.x)
        self.scaled = (train.theta - coco.mean_) / coco.std_
        self.pin_width = strategy_width(
            "modes_theta_a", n_books_from_theta(train.theta.shape[1]), bits.shape[1]
        )

    def nearest(self, theta: np.ndarray, cls: int, m: int, mean: np.ndarray, std: np.ndarray) -> list[int]:
        rows = np.flatnonzero(self.labels == cls)
        d = np.sum((self.scaled[rows] - (theta - mean) / std) ** 2, axis=1)
        out, seen = [], set()
        for r in rows[np.argsort(d, kind="stable")]:
            key = self.bits[r, : self.pin_width].tobytes()
            if key not in seen:
                seen.add(key)
                out.append(int(r))
            if len(out) == m:
                break
        return out


def _rank_key(c: dict) -> tuple[bool, float]:
    return (not c["found"], c["objective"] if c["objective"] is not None else np.inf)


def outcome(head: list[dict], rest: list[dict], safety: dict) -> tuple[float, bool, int, float]:
    """SolverPolicy's rule on pre-solved candidates: ``head`` solved first and judged cheapest
    objective first, then ``rest`` in order; the first that verifies wins, else the safety stages
    (the MPCC step's cost, else the constructive placement's). (cost, none verified, solved, est. ms)."""
    ms = sum(c["solve_ms"] for c in head)
    for n, c in enumerate(sorted(head, key=_rank_key) + rest, start=1):
        if n > len(head):
            ms += c["solve_ms"]
        ms += c["verify_ms"]
        if c["ok"]:
            return c["cost"], False, max(n, len(head)), ms
    cost = safety["mpcc"] if safety["mpcc"] is not None else safety["constructive"]
    return cost, True, len(head) + len(rest), ms


def rules(results: dict[str, list[list[dict]]], k: int) -> dict[str, list[tuple[list[dict], list[dict]]]]:
    """Each source with the first 1, 3, 5, 7 ranked; each bits/x source pair (``coco:S:nearM`` and
    ``cocox:S:nearM``) with the first a binary vectors and the first b stored solutions ranked
    together, then the other binary vectors (coco_miqp_exact's rule at a = 3, b = 5)."""
    out: dict[str, list[tuple[list[dict], list[dict]]]] = {}
    for source, rows in results.items():
        for r in (1, 3, 5, 7):
            out[f"{source}, first {r} ranked"] = [(c[:r], c[r:k]) for c in rows]
        if source.startswith("coco:") and "cocox:" + source[5:] in results:
            xs = results["cocox:" + source[5:]]
            for a, b in ((2, 4), (3, 3), (3, 5), (5, 5), (3, 7)):
                out[f"{source} bits {a} + stored x {b} ranked, then bits"] = [
                    (c[:a] + d[:b], c[a:k]) for c, d in zip(rows, xs, strict=True)
                ]
                out[f"{source} bits {a} + stored x {b} ranked, then x, then bits"] = [
                    (c[:a] + d[:b], d[b:k] + c[a:k]) for c, d in zip(rows, xs, strict=True)
                ]
    return out


@suite("coco_levers", Args)
def run(args: Args) -> list[Row]:
    """Per training size and rule: instances with no verified candidate, mean cost, solves, est. time."""
    args.cache.mkdir(parents=True, exist_ok=True)
    instances = [sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i)) for i in range(args.n_test)]
    bits_solver = Chained(PinnedQP(PinnedQPSettings(pinned=("modes", "theta", "a"))), _exact())
    x_solver = _exact()
    mpcc_step = FromConstructive(_mpcc())
    base_path = args.cache / f"base_{args.n_test}.json"
    if base_path.exists():
        base = json.loads(base_path.read_text())
    else:  # the safety stages' costs per instance: MPCC from the constructive placement, constructive
        base = []
        for inst in instances:
            c = verify(inst, constructive_placement(inst))
            r = mpcc_step.solve(inst)
            m = verify(inst, r.placement) if r.placement is not None else None
            base.append({"constructive": c.cost, "mpcc": m.cost if m is not None and m.success else None})
        base_path.write_text(json.dumps(base))
    dataset = load(args.data, allow_partial=True)
    rows: list[Row] = []
    for size in args.sizes:
        res_path = args.cache / f"cands_{size}_{args.n_test}_{args.k}.json"
        results: dict[str, list[list[dict]]] = json.loads(res_path.read_text()) if res_path.exists() else {}
        train = dataset.solved(size)
        cocos: dict[str, Any] = {}
        members: dict[str, Members] = {}
        knn_b = KNNProposer(KNNConfig(target="binaries")).fit(train)
        knn_x = KNNProposer(KNNConfig(target="x")).fit(train)
        memo: list[dict[tuple[str, bytes], dict]] = [{} for _ in instances]

        def evaluate(i: int, kind: str, vec: np.ndarray, memo: list = memo) -> dict:
            key = (kind, np.asarray(vec).tobytes())
            if key not in memo[i]:
                inst = instances[i]
                t0 = time.perf_counter()
                r = (bits_solver if kind == "bits" else x_solver).solve(inst, vec)
                t1 = time.perf_counter()
                v = verify(inst, r.placement) if r.placement is not None else None
                t2 = time.perf_counter()
                memo[i][key] = {
                    "found": bool(r.found),
                    "objective": None if r.objective is None else float(r.objective),
                    "ok": bool(v is not None and v.success),
                    "cost": None if v is None else float(v.cost),
                    "solve_ms": (t1 - t0) * 1e3,
                    "verify_ms": (t2 - t1) * 1e3 if v is not None else 0.0,
                }
            return memo[i][key]

        for source in args.sources:
            if source in results:
                continue
            parts = source.split(":")
            out = []
            for i, inst in enumerate(instances):
                if parts[0] == "knn_bits":
                    cands = [("bits", v) for v in knn_b.propose(inst.theta, args.k)]
                elif parts[0] == "knn_x":
                    cands = [("x", v) for v in knn_x.propose(inst.theta, args.k)]
                else:
                    strategy = parts[1]
                    hidden = int(parts[3].removeprefix("h")) if len(parts) > 3 else args.hidden
                    name = f"{strategy}_h{hidden}"
                    if name not in cocos:
                        cocos[name], seconds = _coco(strategy, size, train, args.cache, hidden)
                        members[name] = Members(cocos[name], train)
                        p = {"rows": size, "network": name, "classes": cocos[name].n_strategies}
                        if seconds is not None:
                            rows.append(Row("fit_time", seconds, "s", p))
                    coco = cocos[name]
                    if len(parts) == 2:
                        cands = [("bits", v) for v in coco.propose(inst.theta, args.k)]
                    else:
                        m = int(parts[2].removeprefix("near"))
                        order = np.argsort(-coco.scores(inst.theta), kind="stable")
                        picked: list[int] = []
                        for cls in order:
                            picked += members[name].nearest(inst.theta, int(cls), m, coco.mean_, coco.std_)
                            if len(picked) >= args.k:
                                break
                        mem = members[name]
                        kinds = {"coco": ("bits",), "cocox": ("x",), "cocobx": ("bits", "x")}[parts[0]]
                        cands = [
                            (kind, mem.x[r] if kind == "x" else mem.bits[r]) for r in picked for kind in kinds
                        ][: args.k]
                out.append([evaluate(i, kind, vec) for kind, vec in cands])
            results[source] = out
            res_path.write_text(json.dumps(results))
        rows += report(size, results, base, args.k)
    return rows


def report(size: int, results: dict[str, list[list[dict]]], base: list[dict], k: int) -> list[Row]:
    """The rows of every rule at one training size."""
    rows = []
    for name, pairs in rules(results, k).items():
        outs = [outcome(head, rest, b) for (head, rest), b in zip(pairs, base, strict=False)]
        cost, none, solved, ms = (np.array(v, dtype=float) for v in zip(*outs, strict=True))
        p = {"rows": size, "rule": name, "k": k}
        rows += [
            Row("none_verified", 100 * float(none.mean()), "%", p),
            Row("cost_mean", float(cost.mean()), "px²", p),
            Row("solved_per_query", float(solved.mean()), "", p),
            Row("est_median", float(np.median(ms)), "ms", p),
            Row("est_p99", float(np.percentile(ms, 99)), "ms", p),
            Row(
                "any_of_top_k_verifies",
                100 * float(np.mean([any(c["ok"] for c in h + r) for h, r in pairs])),
                "%",
                p,
            ),
        ]
    return rows
