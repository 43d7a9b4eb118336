"""Levers of coco_miqp_exact, measured offline: every candidate of every source re-solved and verified.

    nice -n 10 python benchmarks/coco_levers.py --sizes 100 1000 5000 --n-test 100 --out runs/coco_levers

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
measured solves and verifies: on a loaded machine only the ratios mean anything).
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bookplace.commands.flags import add_dataclass_arguments, dataclass_values  # noqa: E402
from bookshelf_env import TEST_SEED_OFFSET, sample_instance, verify  # noqa: E402


@dataclass(frozen=True)
class Args:
    """Arguments of benchmarks/coco_levers.py."""

    sizes: tuple[int, ...] = field(default=(100, 1000, 5000), metadata={"help": "training sizes"})
    n_test: int = field(default=100, metadata={"help": "test instances (seeds TEST_SEED_OFFSET + i)"})
    k: int = field(default=20, metadata={"help": "candidates per source"})
    data: Path = field(default=Path("/work/main/runs/data/n3_mpcc"), metadata={"help": "MPCC-labelled data"})
    out: Path = field(default=Path("runs/coco_levers"), metadata={"help": "learner cache and results"})
    sources: tuple[str, ...] = field(
        default=(
            "coco:modes_theta_a",
            "coco:all",
            "coco:modes",
            "coco:modes:near1",
            "coco:modes:near3",
            "cocox:modes:near3",
            "coco:modes_theta_a:near3",
            "knn_bits",
            "knn_x",
        ),
        metadata={"help": "candidate sources (see the module docstring)"},
    )
    hidden: int = field(default=1000, metadata={"help": "CoCo hidden units"})


def _coco(strategy: str, size: int, train: Any, out: Path, hidden: int) -> Any:
    from learners.coco import CoCoConfig, CoCoProposer

    path = out / "learners" / f"coco_{strategy}_h{hidden}_{size}"
    if (path / "meta.json").exists():
        return CoCoProposer.load(path)
    t0 = time.perf_counter()
    learner = CoCoProposer(CoCoConfig(hidden=hidden, strategy=strategy)).fit_to(path, train)
    print(
        f"  fitted CoCo {strategy} on {size}: {learner.n_strategies} classes, "
        f"{time.perf_counter() - t0:.0f} s, {len(learner.history_)} epochs",
        flush=True,
    )
    return learner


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


def main(argv: list[str] | None = None) -> None:
    import argparse

    from bookplace.policies.composites import Chained, FromConstructive
    from bookplace.policies.pipelines import _exact, _mpcc
    from learners.dataset import load
    from learners.knn import KNNConfig, KNNProposer
    from solvers.constructive import constructive_placement
    from solvers.pinned_qp import PinnedQP, PinnedQPSettings

    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_dataclass_arguments(parser, Args)
    args = Args(**dataclass_values(parser.parse_args(argv), Args))
    args.out.mkdir(parents=True, exist_ok=True)
    instances = [sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i)) for i in range(args.n_test)]
    bits_solver = Chained(PinnedQP(PinnedQPSettings(pinned=("modes", "theta", "a"))), _exact())
    x_solver = _exact()
    mpcc_step = FromConstructive(_mpcc())
    base_path = args.out / f"base_{args.n_test}.json"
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
    for size in args.sizes:
        res_path = args.out / f"cands_{size}_{args.n_test}_{args.k}.json"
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
            t0 = time.perf_counter()
            rows = []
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
                        cocos[name] = _coco(strategy, size, train, args.out, hidden)
                        members[name] = Members(cocos[name], train)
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
                rows.append([evaluate(i, kind, vec) for kind, vec in cands])
            results[source] = rows
            print(f"  {size} {source}: {time.perf_counter() - t0:.0f} s", flush=True)
            res_path.write_text(json.dumps(results))
        report(size, results, base, args.k)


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


def report(size: int, results: dict[str, list[list[dict]]], base: list[dict], k: int) -> None:
    print(f"\n### {size} training instances\n")
    print(
        "| rule | none verified (MPCC step answers) | mean cost px² over all | solved / query "
        "| est. ms median / p99 | any of top k verifies |"
    )
    print("|---|---|---|---|---|---|")
    for name, rows in rules(results, k).items():
        outs = [outcome(head, rest, b) for (head, rest), b in zip(rows, base, strict=False)]
        cost, none, solved, ms = (np.array(v, dtype=float) for v in zip(*outs, strict=True))
        anyk = np.mean([any(c["ok"] for c in head + rest) for head, rest in rows])
        print(
            f"| {name} | {none.mean():.2%} | {cost.mean():.0f} | {solved.mean():.1f} "
            f"| {np.median(ms):.1f} / {np.percentile(ms, 99):.1f} | {anyk:.1%} |"
        )
    print(flush=True)


if __name__ == "__main__":
    main()
