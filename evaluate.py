"""Benchmark sweep: methods × training sizes × a fixed seeded test set, beside the paper's Table I.

    python evaluate.py --quick --out runs/quick          # a few minutes on 2 cores
    python evaluate.py --out runs/full                   # 400 test instances, every method

Writes into --out: results.jsonl (one record per method, data size and instance; a rerun resumes
where it stopped), summary.md and summary.csv (success as judged by ``verify`` beside the solver's
own claim, times, objective, trials, and the paper's numbers), and PNG plots. Success is never a
solver's status: every record's ``verified_success`` comes from ``bookshelf_env.verify``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from bookshelf_env import GeneratorConfig, Instance, sample_instance, verify
from solvers.result import SolveResult

TEST_SEED_OFFSET = 1_000_000  # test instances use seeds from here; training data stays below
# --quick runs these (every method a few minutes can afford); Bonmin and CoCo are left to full runs.
QUICK_METHODS = (
    "constructive",
    "mpcc_zero",
    "mpcc_manual",
    "mpcc_constructive",
    "admm",
    "knn_mpcc",
    "knn_miqp",
)


@dataclass(frozen=True)
class Method:
    """A row family of Table I: how to build its solver, and what the paper reported for it."""

    label: str  # the paper's method column
    note: str  # the paper's note column
    solver: str  # the backend(s) doing the work here
    make: Callable[[Args, int], Any]  # (args, data size) -> object with solve(instance) -> SolveResult
    data_driven: bool = False
    needs_before_scene: bool = False  # reads privileged information Θ does not carry
    paper: dict[int, tuple[str, str, str, str, str]] = field(default_factory=dict)
    # data size -> paper's (success, avg time, max time, avg objective, avg trials)


def _constructive(args: Args, size: int):
    from solvers.constructive import ConstructiveSolver

    return ConstructiveSolver()


def _mpcc(guess: str) -> Callable[[Args, int], Any]:
    def make(args: Args, size: int):
        from solvers.mpcc import MPCCSolver
        from solvers.policy import SolverPolicy

        return SolverPolicy(MPCCSolver(), guess=guess)

    return make


def training_data(args: Args, size: int):
    """The first ``size`` verified-successful rows (by seed) of the cached MPCC-labelled dataset.

    Data size counts solved training instances, as in the paper. The dataset lives in
    ``--data-dir/n{N}_mpcc``; missing rows are generated (resumably) on demand.
    """
    from learners.dataset import GenerationConfig, generate, load

    directory = args.data_dir / f"n{args.n_books}_mpcc"
    have, rows, rate, shard = 0, 0, 0.6, 50
    for _ in range(10):  # each round re-estimates the solved rate from what was labelled so far
        if (directory / "meta.json").exists():
            shard = json.loads((directory / "meta.json").read_text())["spec"]["shard_size"]
            data = load(directory, allow_partial=True)
            have, rows = int(data["success"].sum()), len(data)
            rate = max(0.05, float(data["success"].mean())) if rows else rate
        if have >= size:
            break
        n = rows + int(np.ceil((size - have) / rate * 1.15 / shard) * shard)
        print(f"labelling training data in {directory}: {n} rows for {size} solved instances")
        generate(GenerationConfig(n=n, n_books=args.n_books, jobs=args.jobs, shard_size=shard), directory)
    train = load(directory, allow_partial=True).solved(size)
    if len(train.theta) < size:
        raise RuntimeError(f"{directory} yields only {len(train.theta)} solved rows, fewer than {size}")
    train.meta["directory"] = str(directory)
    return train


def _knn(target: str, backend: str, k: int) -> Callable[[Args, int], Any]:
    def make(args: Args, size: int):
        from learners.knn import KNNConfig, KNNProposer
        from solvers.policy import SolverPolicy

        proposer = KNNProposer(KNNConfig(target=target)).fit(training_data(args, size))
        return SolverPolicy(_backend(backend), proposer=proposer, k=k)

    return make


def _coco_policy(hidden: int, tag: str) -> Callable[[Args, int], Any]:
    def make(args: Args, size: int):
        from learners.coco import CoCoConfig, CoCoProposer
        from solvers.policy import SolverPolicy

        path = args.data_dir / "learners" / f"{tag}_n{args.n_books}_{size}"
        if (path / "meta.json").exists():
            proposer = CoCoProposer.load(path, n_books=args.n_books)
        else:
            proposer = CoCoProposer(CoCoConfig(hidden=hidden)).fit_to(path, training_data(args, size), True)
        return SolverPolicy(_backend("pinned_qp"), proposer=proposer, k=10)

    return make


_coco = _coco_policy(10_000, "coco")  # the paper's (CoCo code's) layer


def _backend(name: str):
    if name == "mpcc":
        from solvers.mpcc import MPCCSolver

        return MPCCSolver()
    if name == "pinned_qp_polish":
        from solvers.polish import PolishedPinnedQP

        return PolishedPinnedQP()
    from solvers.pinned_qp import PinnedQP

    return PinnedQP()


def _bc_mpcc(args: Args, size: int):
    from learners.bc import BCConfig, BCProposer
    from solvers.policy import SolverPolicy

    path = args.data_dir / "learners" / f"bc_n{args.n_books}_{size}"
    if (path / "meta.json").exists():
        proposer = BCProposer.load(path, n_books=args.n_books)
    else:
        proposer = BCProposer(BCConfig(ensemble=3)).fit(training_data(args, size))
        proposer.save(path)
    return SolverPolicy(_backend("mpcc"), proposer=proposer, k=3)


def _admm(args: Args, size: int):
    from solvers.admm import ADMMSolver
    from solvers.policy import SolverPolicy

    return SolverPolicy(ADMMSolver(), guess="manual")


def _bonmin(args: Args, size: int):
    from solvers.bonmin import BonminSolver
    from solvers.policy import SolverPolicy

    return SolverPolicy(BonminSolver(), guess="manual")


def _miqp_full(args: Args, size: int):
    from solvers.miqp import MIQPSolver
    from solvers.policy import SolverPolicy

    return SolverPolicy(MIQPSolver(), guess=None)


class DirectPolicy:
    """A regressor's solution vector read as a placement, with no solver: the learner alone.

    ``found`` is True whenever a placement came out (a regressor claims nothing), so only
    ``verify`` says whether it worked.
    """

    def __init__(self, proposer: Any, n_books: int) -> None:
        from solvers.model import BookshelfModel

        self.proposer, self.model = proposer, BookshelfModel(n_books)

    def solve(self, instance: Instance) -> SolveResult:
        start = time.perf_counter()
        placement = self.model.placement(self.proposer.predict(instance.theta))
        elapsed = time.perf_counter() - start
        return SolveResult(True, placement, None, "regressed", 1, elapsed, elapsed)


def _bc_direct(args: Args, size: int):
    return DirectPolicy(_bc_mpcc(args, size).proposer, args.n_books)


def _mpcc_constructive(args: Args, size: int):
    from solvers.constructive import ConstructiveProposer
    from solvers.mpcc import MPCCSolver
    from solvers.policy import SolverPolicy

    shelf = GeneratorConfig(n_books=args.n_books).resolved_shelf  # Θ does not carry the shelf
    return SolverPolicy(MPCCSolver(), proposer=ConstructiveProposer(shelf), k=1, shelf=shelf)


METHODS: dict[str, Method] = {
    "constructive": Method("Constructive", "gap, else all upright", "rule", _constructive),
    "mpcc_zero": Method(
        "Zero-guess MPCC",
        "zero initial guess",
        "IPOPT",
        _mpcc("zero"),
        paper={0: ("<1%", "/", "/", "/", "/")},
    ),
    "mpcc_manual": Method(
        "Manual-guess MPCC",
        "one manual guess",
        "IPOPT",
        _mpcc("manual"),
        needs_before_scene=True,
        paper={0: ("78.25%", "29 ms", "198 ms", "-8620", "1")},
    ),
    "mpcc_constructive": Method(
        "Constructive-guess MPCC (ours)",
        "constructive placement as the guess; Θ only",
        "IPOPT",
        _mpcc_constructive,
    ),
    "admm": Method(
        "ADMM",
        "ADMM for MINLP, manual guess",
        "SCIP+IPOPT",
        _admm,
        needs_before_scene=True,
        paper={0: ("96.5%", "260 ms", "1.29 s", "-7250", "4.73")},
    ),
    "bonmin": Method(
        "Bonmin (B-BB)",
        "exact MIBLP, manual guess",
        "Bonmin",
        _bonmin,
        needs_before_scene=True,
    ),
    "miqp_full": Method(
        "Full MIQP",
        "SCIP, 60 s limit, MPCC start (cold: no solution in 60 s)",
        "SCIP",
        _miqp_full,
        needs_before_scene=True,
    ),
    "knn_mpcc": Method(
        "Data-driven MPCC",
        "KNN top 3",
        "IPOPT",
        _knn("x", "mpcc", 3),
        data_driven=True,
        paper={
            100: ("93.25%", "61 ms", "257 ms", "-7982", "1.27"),
            500: ("97.75%", "30 ms", "128 ms", "-8492", "1.05"),
            1000: ("99.40%", "28 ms", "110 ms", "-8506", "1.02"),
        },
    ),
    "knn_miqp": Method(
        "Data-driven MIQP",
        "KNN top 10",
        "pinned QP",
        _knn("binaries", "pinned_qp", 10),
        data_driven=True,
        paper={},  # the paper: "similar to CoCo", no numbers
    ),
    "knn_miqp_polish": Method(
        "Data-driven MIQP + polish (ours)",
        "KNN top 10, pinned QP then exact polish",
        "PIQP+IPOPT",
        _knn("binaries", "pinned_qp_polish", 10),
        data_driven=True,
    ),
    "bc_mpcc": Method(
        "BC-warm-started MPCC (ours)",
        "behaviour cloning, ensemble of 3, top 3",
        "IPOPT",
        _bc_mpcc,
        data_driven=True,
    ),
    "bc_direct": Method(
        "BC as a direct policy (ours)",
        "behaviour cloning, placement read off x, no solver",
        "none",
        _bc_direct,
        data_driven=True,
    ),
    "coco_miqp": Method(
        "Data-driven MIQP",
        "CoCo top 10",
        "pinned QP",
        _coco,
        data_driven=True,
        paper={
            15000: ("94.50%", "65 ms", "190 ms", "-8637", "4.85"),
            30000: ("95.50%", "45 ms", "182 ms", "-8631", "3.85"),
            80000: ("98.75%", "16 ms", "174 ms", "-8607", "2.57"),
        },
    ),
    "coco_miqp_small": Method(
        "Data-driven MIQP (ours: small CoCo)",
        "CoCo, 1000 hidden units, top 10",
        "pinned QP",
        _coco_policy(1000, "coco_small"),
        data_driven=True,
    ),
}


def register_method(name: str, method: Method, overwrite: bool = False) -> None:
    """Add a method (e.g. a plugged-in proposer or SB3 model) to the sweep under ``name``.

    Registered methods live in this process: run them with ``--jobs 1``.
    """
    if not name or not name.replace("_", "").isalnum() or name != name.lower():
        raise ValueError(f"method ids are short lowercase names like 'knn_mpcc', got {name!r}")
    if name in METHODS and not overwrite:
        raise ValueError(f"method {name!r} is already registered (pass overwrite=True to replace it)")
    METHODS[name] = method


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field is a flag of the same name)."""

    out: Path = Path("runs/eval")  # output folder
    methods: tuple[str, ...] = ()  # method ids; empty: every available method
    sizes: tuple[int, ...] = (100, 500, 1000)  # training sizes for data-driven methods
    n_test: int = 400  # test instances
    n_books: int = 3  # stored books N
    seed: int = 0  # test seeds are TEST_SEED_OFFSET + seed + i
    theta_file: Path | None = None  # evaluate on Θ vectors from a .npy/.json/.csv file instead
    data_dir: Path = Path("runs/data")  # cache of training data and learners
    jobs: int = 1  # worker processes
    quick: bool = False  # 20 instances, small sizes: the README's main command
    pictures: int = 3  # solved shelves drawn per method
    summary_only: bool = False  # no solving: summarise what results.jsonl in --out already holds

    def __post_init__(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"unknown method(s) {unknown}; available: {sorted(METHODS)}")
        if self.n_test < 1 or self.jobs < 1 or self.n_books < 1:
            raise ValueError("--n-test, --jobs and --n-books must be >= 1")
        if any(s < 1 for s in self.sizes):
            raise ValueError(f"--sizes must be positive, got {self.sizes}")


def parse_args(argv: list[str] | None = None) -> Args:
    """Map the Args dataclass to argparse flags."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    defaults = Args()
    for f in dataclasses.fields(Args):
        flag = "--" + f.name.replace("_", "-")
        default = getattr(defaults, f.name)
        if f.type == "bool":
            parser.add_argument(flag, action="store_true")
        elif f.name in ("methods", "sizes"):
            kind = int if f.name == "sizes" else str
            parser.add_argument(flag, nargs="+", type=kind, default=list(default))
        elif f.name in ("out", "data_dir", "theta_file"):
            parser.add_argument(flag, type=Path, default=default)
        else:
            parser.add_argument(flag, type=int, default=default)
    ns = vars(parser.parse_args(argv))
    ns["methods"], ns["sizes"] = tuple(ns["methods"]), tuple(ns["sizes"])
    if ns["quick"]:
        ns["n_test"] = min(ns["n_test"], 20)
        ns["sizes"] = (100,)
        ns["methods"] = ns["methods"] or QUICK_METHODS
    return Args(**ns)


# ---- test set -------------------------------------------------------------------------------


def test_set(args: Args) -> list[tuple[int, Instance]]:
    """(seed, instance) pairs: generated from fixed seeds, or rebuilt from a Θ file (seed = row)."""
    cfg = GeneratorConfig(n_books=args.n_books)
    if args.theta_file is not None:
        thetas = load_thetas(args.theta_file)
        return [(i, Instance.from_theta(t, cfg.resolved_shelf)) for i, t in enumerate(thetas[: args.n_test])]
    seeds = [TEST_SEED_OFFSET + args.seed + i for i in range(args.n_test)]
    return [(s, sample_instance(np.random.default_rng(s), cfg)) for s in tqdm(seeds, desc="test set")]


def load_thetas(path: Path) -> np.ndarray:
    """Θ vectors, one per row, from .npy, .json (list of lists) or .csv."""
    if path.suffix == ".npy":
        thetas = np.load(path)
    elif path.suffix == ".json":
        thetas = np.array(json.loads(path.read_text()), dtype=float)
    elif path.suffix == ".csv":
        thetas = np.loadtxt(path, delimiter=",", ndmin=2)
    else:
        raise ValueError(f"--theta-file must be .npy, .json or .csv, got {path}")
    if thetas.ndim != 2 or (thetas.shape[1] - 2) % 5:
        raise ValueError(f"{path} must hold rows of 5N + 2 numbers, got shape {thetas.shape}")
    return thetas


# ---- running ---------------------------------------------------------------------------------


def record(method: str, size: int, seed: int, inst: Instance, result: SolveResult, solver: str) -> dict:
    """One results.jsonl record, with success decided by verify."""
    verdict = verify(inst, result.placement) if result.placement is not None else None
    return {
        "method": method,
        "data_size": size,
        "seed": seed,
        "theta": inst.theta.tolist(),
        "instance": inst.to_dict(),
        "placement": None if result.placement is None else np.asarray(result.placement).tolist(),
        "verified_success": bool(verdict is not None and verdict.success),
        "solver_success": bool(result.found),
        "solver_status": result.status,
        "objective": None if verdict is None else verdict.objective,
        "cost": None if verdict is None else verdict.cost,
        "solve_time_s": result.wall_time,
        "solver_time_s": result.solver_time,
        "trials": result.trials,
        "solver": solver,
        "violations": [] if verdict is None else [str(v) for v in verdict.violations],
    }


CHUNK = 5  # instances per unit of work: the granularity of progress and of resuming
_SOLVERS: dict[tuple[str, int], Any] = {}  # per process: each (method, size) is built once


def solver_for(args: Args, method: str, size: int):
    """The method's solver (or policy) for ``size``, built once per process."""
    key = (method, size)
    if key not in _SOLVERS:
        _SOLVERS[key] = METHODS[method].make(args, size)
    return _SOLVERS[key]


def _run_chunk(job: tuple[Args, str, int, list[tuple[int, dict]]]) -> list[dict]:
    args, method, size, items = job
    solver = solver_for(args, method, size)
    out = []
    for seed, inst_dict in items:
        inst = Instance.from_dict(inst_dict)
        out.append(record(method, size, seed, inst, solver.solve(inst), METHODS[method].solver))
    return out


def load_done(path: Path) -> dict[tuple[str, int, int], dict]:
    """Records already written; a torn last line (an interrupted run) is dropped."""
    done: dict[tuple[str, int, int], dict] = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[(rec["method"], rec["data_size"], rec["seed"])] = rec
    return done


def run(args: Args) -> list[dict]:
    """Evaluate every (method, size) on the test set, appending to results.jsonl as it goes."""
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "results.jsonl"
    done = load_done(path)
    # Rewrite what survived, so a torn line from an interrupted run cannot linger.
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    os.replace(tmp, path)
    tests = test_set(args)
    methods = args.methods or tuple(METHODS)
    jobs = []
    for method in methods:
        spec = METHODS[method]
        if spec.needs_before_scene and args.theta_file is not None:
            print(f"skipping {method}: it reads the before-scene, which a Θ file does not carry")
            continue
        for size in args.sizes if spec.data_driven else (0,):
            todo = [(s, i.to_dict()) for s, i in tests if (method, size, s) not in done]
            if todo and spec.data_driven and args.jobs > 1:
                solver_for(args, method, size)  # data and learners are made (and cached) once, here
            jobs += [(args, method, size, todo[k : k + CHUNK]) for k in range(0, len(todo), CHUNK)]
    total = sum(len(j[3]) for j in jobs)
    with open(path, "a") as sink, tqdm(total=total, desc="evaluate", unit="solve") as bar:
        if args.jobs == 1:
            chunks = map(_run_chunk, jobs)
        else:
            import multiprocessing as mp

            pool = mp.get_context("spawn").Pool(args.jobs)
            chunks = pool.imap_unordered(_run_chunk, jobs)
        for recs in chunks:
            for rec in recs:
                sink.write(json.dumps(rec) + "\n")
                done[(rec["method"], rec["data_size"], rec["seed"])] = rec
            sink.flush()
            bar.update(len(recs))
        if args.jobs > 1:
            pool.close()
    wanted = {s for s, _ in tests}
    return [r for r in done.values() if r["seed"] in wanted and r["method"] in methods]


# ---- summary ---------------------------------------------------------------------------------


SUMMARY_COLUMNS = [
    "method",
    "data_size",
    "n",
    "verified_success",
    "solver_success",
    "avg_time_ms",
    "median_time_ms",
    "max_time_ms",
    "avg_objective",
    "avg_trials",
    "solver",
    "paper_success",
    "paper_avg_time",
    "paper_max_time",
    "paper_avg_objective",
    "paper_avg_trials",
]


def summarise(records: list[dict], n_books: int = 3) -> list[dict]:
    """One row per (method, data size). Times, objective and trials are over verified successes."""
    rows = []
    keys = sorted(
        {(r["method"], r["data_size"]) for r in records}, key=lambda k: (list(METHODS).index(k[0]), k[1])
    )
    for method, size in keys:
        recs = [r for r in records if r["method"] == method and r["data_size"] == size]
        ok = [r for r in recs if r["verified_success"]]
        # The paper's Table I is for N = 3 only.
        paper = METHODS[method].paper.get(size, ("",) * 5) if n_books == 3 else ("",) * 5
        rows.append(
            {
                "method": method,
                "data_size": size,
                "n": len(recs),
                "verified_success": f"{len(ok) / len(recs):.2%}",
                "solver_success": f"{np.mean([r['solver_success'] for r in recs]):.2%}",
                "avg_time_ms": f"{np.mean([r['solve_time_s'] for r in ok]) * 1e3:.1f}" if ok else "/",
                "median_time_ms": f"{np.median([r['solve_time_s'] for r in ok]) * 1e3:.1f}" if ok else "/",
                "max_time_ms": f"{np.max([r['solve_time_s'] for r in ok]) * 1e3:.1f}" if ok else "/",
                "avg_objective": f"{np.mean([r['objective'] for r in ok]):.0f}" if ok else "/",
                "avg_trials": f"{np.mean([r['trials'] for r in ok]):.2f}" if ok else "/",
                "solver": recs[0]["solver"],
                "paper_success": paper[0],
                "paper_avg_time": paper[1],
                "paper_max_time": paper[2],
                "paper_avg_objective": paper[3],
                "paper_avg_trials": paper[4],
            }
        )
    return rows


def write_summary(rows: list[dict], args: Args) -> str:
    """summary.csv and summary.md; returns the markdown table."""
    with open(args.out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    head = (
        "| method | data | n | verified success | solver-claimed | avg time | median time | max time "
        "| avg obj | avg trials | solver | paper: success | avg time | max time | avg obj | trials |"
    )
    lines = [head, "|" + "---|" * len(SUMMARY_COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join(str(r[c]) for c in SUMMARY_COLUMNS) + " |")
    table = "\n".join(lines)
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        commit = ""
    header = (
        f"# Evaluation summary\n\n{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{platform.machine()}, {os.cpu_count()} cores, commit {commit or 'unknown'}\n\n"
        f"Command: `python {' '.join(sys.argv)}`\n\n"
        "Times in ms (online wall clock); time, objective (px², constant dropped) and trials "
        "are averaged over verified successes; success is judged by `verify`.\n\n"
    )
    (args.out / "summary.md").write_text(header + table + "\n")
    return table


def write_plots(records: list[dict], args: Args) -> None:
    """Success against data size, solve-time distributions, and a few solved shelves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bookshelf_env.render import render_scene

    methods = [m for m in METHODS if any(r["method"] == m for r in records)]
    fig, ax = plt.subplots(figsize=(6, 4))
    for m in methods:
        sizes = sorted({r["data_size"] for r in records if r["method"] == m})
        rates = [
            np.mean([r["verified_success"] for r in records if r["method"] == m and r["data_size"] == s])
            for s in sizes
        ]
        if METHODS[m].data_driven:
            ax.plot(sizes, rates, marker="o", label=m)
        else:
            ax.axhline(
                rates[0], linestyle="--", linewidth=1, label=f"{m} (no data)", color=f"C{methods.index(m)}"
            )
    if any(METHODS[m].data_driven for m in methods):
        ax.set_xscale("log")
    ax.set(
        xlabel="training instances (solved)",
        ylabel="verified success rate",
        ylim=(-0.02, 1.02),
        title="Success against data size",
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "success_vs_data.png", dpi=120)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    groups = [
        (
            f"{m}\n{s}" if METHODS[m].data_driven else m,
            [r["solve_time_s"] * 1e3 for r in records if r["method"] == m and r["data_size"] == s],
        )
        for m in methods
        for s in sorted({r["data_size"] for r in records if r["method"] == m})
    ]
    ax.boxplot([g[1] for g in groups], tick_labels=[g[0] for g in groups])
    ax.set(ylabel="solve time [ms] (log)", yscale="log", title="Solve-time distributions (all attempts)")
    ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "solve_times.png", dpi=120)
    plt.close(fig)

    for m in methods:
        solved = [r for r in records if r["method"] == m and r["verified_success"]][: args.pictures]
        if not solved:
            continue
        fig, axes = plt.subplots(1, len(solved), figsize=(3.2 * len(solved), 2.6), squeeze=False)
        for ax, r in zip(axes[0], solved, strict=True):
            inst = Instance.from_dict(r["instance"])
            ax.imshow(render_scene(inst, np.array(r["placement"]), verify(inst, np.array(r["placement"]))))
            ax.set_title(f"seed {r['seed']}: cost {r['cost']:.0f} px²", fontsize=8)
            ax.axis("off")
        fig.suptitle(f"{m}: solved shelves (stored blue, inserted orange)", fontsize=9)
        fig.tight_layout()
        fig.savefig(args.out / f"shelves_{m}.png", dpi=110)
        plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    if args.summary_only:
        records = list(load_done(args.out / "results.jsonl").values())
        records = [r for r in records if not args.methods or r["method"] in args.methods]
        if not records:
            raise SystemExit(f"no records in {args.out / 'results.jsonl'} to summarise")
    else:
        records = run(args)
    rows = summarise(records, args.n_books)
    table = write_summary(rows, args)
    write_plots(records, args)
    print(table)
    print(f"\nwrote {args.out}/results.jsonl, summary.md, summary.csv and PNG plots")


if __name__ == "__main__":
    main()
