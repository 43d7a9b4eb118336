"""Collect (MIPLearn's first step): solve many seeded instances offline with a label policy and store
them as a dataset (:mod:`learners.dataset`), in parallel worker processes or on Ray, resumably.

A row is the instance of a seed (``sample_instance(default_rng(seed))``), its Θ, the label policy's
model solution x and multipliers, the placement, the 130-vector of binaries (:mod:`solvers.miqp`
layout), objective, solver status and time, the verify verdict (success, feasible, stable,
violation kinds) and the pinned QP of the label (found, objective, time): the columns
:data:`learners.dataset.COLUMNS`.

Labels: ``"mpcc"`` (default): the policy ``mpcc_manual`` (the exact MPCC from the manual guess,
IPOPT, tens of ms), mapped to modes and first-match sections; ``"miqp"``: ``miqp_full`` (the full
MIQP with SCIP, about 1 s with its MPCC start); ``"best"``: several starts
(:class:`bookplace.policies.best_of.BestOfStarts`), each judged by verify; the row holds the
cheapest verified one, and :data:`learners.dataset.BEST_COLUMNS` which start won and every start's
verdict, objective and time. Its spec has a ``"best"`` entry the others lack, so its datasets never
mix with theirs. Its ``solve_time`` is the wall clock of every start; when the winner is the
constructive placement, which has no model vector, ``x`` (and so ``binaries``) is built from its
poses (:func:`solvers.guesses.guess_from_placement`); ``lam_x`` and ``lam_g`` are NaN unless an
MPCC start won.
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from bookshelf_env.generator import TEST_SEED_OFFSET
from learners.dataset import (
    FORMAT_VERSION,
    LABELS,
    Dataset,
    ShardJob,
    check_spec,
    load,
    plan_shards,
    read_meta,
    shard_status,
    write_shard,
)
from learners.files import write_atomically

# each label source is a policy of the composition layer: the MPCC from the manual guess, or the
# full MIQP started from that MPCC's solution (bookplace.policies.composites.StartedMIQP); "best" is the
# cheapest verified answer of several starts (bookplace.policies.best_of.BestOfStarts, no registry name)
LABEL_POLICIES = {"mpcc": "mpcc_manual", "miqp": "miqp_full"}


# ---- the worker side: solvers live once per process ----
_SOLVERS: dict[str, Any] = {}


def _solvers(label: str, miqp_time_limit: float, n_books: int) -> dict[str, Any]:
    """The label policy (:data:`LABEL_POLICIES`) and the pinned QP that checks each label."""
    if "pinned" not in _SOLVERS:
        from solvers.pinned_qp import PinnedQP

        _SOLVERS["pinned"] = PinnedQP()
    key = (label, miqp_time_limit, n_books)
    if key not in _SOLVERS and label == "best":
        from bookplace.policies.best_of import BestOfStarts

        _SOLVERS[key] = BestOfStarts(n_books)
    if key not in _SOLVERS:
        from bookplace.policies.registry import make_policy

        options = {"time_limit": miqp_time_limit} if label == "miqp" else {}
        _SOLVERS[key] = make_policy(LABEL_POLICIES[label], n_books=n_books, **options)
    return {"pinned": _SOLVERS["pinned"], "label": _SOLVERS[key]}


def label_instance(
    seed: int, n_books: int, label: str = "mpcc", miqp_time_limit: float = 60.0
) -> dict[str, Any]:
    """Generate and label the instance of ``seed``: one dataset row (:data:`COLUMNS`, and for
    ``label="best"`` also :data:`BEST_COLUMNS`)."""
    from bookshelf_env import GeneratorConfig, sample_instance, verify
    from solvers.guesses import guess_from_placement

    s = _solvers(label, miqp_time_limit, n_books)
    instance = sample_instance(np.random.default_rng(seed), GeneratorConfig(n_books=n_books))
    pinned = s["pinned"]
    layout = pinned.binary_layout(instance)
    n_vars = layout.model.layout.n_vars
    start = time.perf_counter()
    res = s["label"].solve(instance)
    solve_time = time.perf_counter() - start
    res_x = res.x
    if label == "best" and res_x is None and res.placement is not None:
        # the constructive placement (a start's safety net) has no model vector: its poses make one
        res_x = guess_from_placement(layout.model, instance.sizes, res.placement)
    x = res_x if res_x is not None else np.full(n_vars, np.nan)
    # the MPCC label's multipliers (NaN where the label has none, e.g. the MIQP's or a backend error)
    n_g = _mpcc_rows(n_books)
    lam_x = np.asarray(res.extras.get("lam_x", np.full(n_vars, np.nan)), dtype=float)
    lam_g = np.asarray(res.extras.get("lam_g", np.full(n_g, np.nan)), dtype=float)
    if label == "miqp" or lam_x.shape != (n_vars,) or lam_g.shape != (n_g,):
        lam_x, lam_g = np.full(n_vars, np.nan), np.full(n_g, np.nan)
    if label == "miqp" and res.binaries is not None:
        bits = res.binaries
    elif res_x is not None:
        bits = layout.encode(res_x)
    else:
        bits = np.zeros(layout.n_bits, dtype=np.int8)
    placement = res.placement if res.placement is not None else np.full((n_books + 1, 3), np.nan)
    if label == "best":  # the winner's placement, verified already when the starts were judged
        verdict = res.extras["best_of"]["verdict"]
    else:
        verdict = verify(instance, res.placement) if res.placement is not None else None
    qp = pinned.solve(instance, bits) if res_x is not None else None
    row = {
        "seed": seed,
        "theta": instance.theta,
        "x": x,
        "lam_x": lam_x,
        "lam_g": lam_g,
        "placement": placement,
        "binaries": np.asarray(bits, dtype=np.int8),
        "objective": np.nan if res.objective is None else res.objective,
        "found": res.found,
        "status": res.status,
        "solve_time": solve_time,
        "success": bool(verdict and verdict.success),
        "feasible": bool(verdict and verdict.feasible),
        "stable": bool(verdict and verdict.stable),
        "violations": ",".join(sorted(verdict.kinds())) if verdict else "not_found",
        "pinned_found": bool(qp and qp.found),
        "pinned_objective": np.nan if qp is None or qp.objective is None else qp.objective,
        "pinned_time": np.nan if qp is None else qp.wall_time,
    }
    if label == "best":
        row.update(start_columns(res.extras["best_of"]))
    return row


def start_columns(best_of: dict[str, Any]) -> dict[str, Any]:
    """The :data:`BEST_COLUMNS` of a row from a ``BestOfStarts`` result's ``extras["best_of"]``."""
    outcomes = best_of["outcomes"]
    return {
        "label_start": best_of["start"],
        "start_success": np.array([o.success for o in outcomes], dtype=bool),
        "start_objective": np.array([o.objective for o in outcomes], dtype=float),
        "start_found": np.array([o.found for o in outcomes], dtype=bool),
        "start_fallback": np.array([o.fallback for o in outcomes], dtype=bool),
        "start_time": np.array([o.time for o in outcomes], dtype=float),
    }


_N_ROWS: dict[int, int] = {}


def _mpcc_rows(n_books: int) -> int:
    """Rows of the MPCC's g for N (the length of lam_g): families A, C, E–L plus one per binary."""
    if n_books not in _N_ROWS:
        from solvers.model import FAMILIES, BookshelfModel

        model = BookshelfModel(n_books)
        rows = model.rows(np.zeros(model.layout.n_vars), np.ones(model.theta_size),
                          [f for f in FAMILIES if f not in ("B", "D")])  # fmt: skip
        _N_ROWS[n_books] = len(rows) + model.layout.n_binaries
    return _N_ROWS[n_books]


# ---- the dataset: configuration, shards, the driver ----
BACKENDS = ("process", "ray")


@dataclass(frozen=True)
class GenerationConfig:
    """What to generate; everything except ``n``, ``jobs``, ``backend``, ``ray_address``, ``max_shards``
    and ``progress`` is the spec."""

    n: int = 1000  # rows (instances), seeds seed_start .. seed_start + n − 1
    n_books: int = 3  # N stored books
    label: Literal["mpcc", "miqp", "best"] = "mpcc"
    seed_start: int = 0
    shard_size: int = 50  # rows per shard file
    jobs: int = 2  # worker processes (or Ray CPUs)
    backend: Literal["process", "ray"] = "process"
    # backend "ray" only: None starts a private local Ray with `jobs` CPUs (or joins $RAY_ADDRESS's
    # cluster); "auto" or "host:port" joins a running cluster (`ray start`), whose CPUs then decide
    ray_address: str | None = None
    miqp_time_limit: float = 60.0  # s, per instance when label == "miqp"
    max_shards: int | None = None  # stop after writing this many new shards (tests, budgets)
    progress: bool = True  # tqdm bar

    def __post_init__(self) -> None:
        for name in ("n", "n_books", "shard_size", "jobs"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"GenerationConfig.{name} must be an int >= 1, got {v!r}")
        if not isinstance(self.seed_start, int) or self.seed_start < 0:
            raise ValueError(f"GenerationConfig.seed_start must be an int >= 0, got {self.seed_start!r}")
        if self.seed_start < TEST_SEED_OFFSET < self.seed_start + self.n:
            raise ValueError(
                f"seeds {self.seed_start}..{self.seed_start + self.n - 1} cross TEST_SEED_OFFSET = "
                f"{TEST_SEED_OFFSET}: training seeds must stay below it and test seeds at or above it"
            )
        if self.label not in LABELS:
            raise ValueError(f"GenerationConfig.label must be one of {LABELS}, got {self.label!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"GenerationConfig.backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.ray_address is not None and (not isinstance(self.ray_address, str) or not self.ray_address):
            raise ValueError(
                f"GenerationConfig.ray_address must be None or a non-empty str, got {self.ray_address!r}"
            )
        if self.ray_address is not None and self.backend != "ray":
            raise ValueError(
                f"GenerationConfig.ray_address ({self.ray_address!r}) needs backend='ray', "
                f"got {self.backend!r}"
            )
        if not np.isfinite(self.miqp_time_limit) or self.miqp_time_limit <= 0:
            raise ValueError(
                f"GenerationConfig.miqp_time_limit must be positive, got {self.miqp_time_limit!r}"
            )
        if self.max_shards is not None and (not isinstance(self.max_shards, int) or self.max_shards < 0):
            raise ValueError(
                f"GenerationConfig.max_shards must be None or an int >= 0, got {self.max_shards!r}"
            )

    def spec(self) -> dict[str, Any]:
        """The settings a stored dataset must share to be resumed or loaded."""
        from bookshelf_env import GeneratorConfig, Tolerances
        from solvers.miqp import MIQPSettings
        from solvers.model import ModelConfig
        from solvers.mpcc import MPCCSettings
        from solvers.pinned_qp import PinnedQPSettings
        from solvers.relaxation import GridConfig

        spec: dict[str, Any] = {
            "format_version": FORMAT_VERSION,
            "n_books": self.n_books,
            "label": self.label,
            "seed_start": self.seed_start,
            "shard_size": self.shard_size,
            "generator": _jsonable(asdict(GeneratorConfig(n_books=self.n_books))),
            "model": _jsonable(asdict(ModelConfig())),
            "grid": _jsonable(asdict(GridConfig())),
            "mpcc": _jsonable(asdict(MPCCSettings())),
            # "polish" was a PinnedQPSettings switch (always off for labels) before the polish became a
            # pipeline step; it stays in the spec so datasets written before still load
            "pinned_qp": _jsonable({**asdict(PinnedQPSettings()), "polish": False}),
            # the success column depends on these; the early stop at rest gives identical verdicts
            # (tests/test_fast_verify.py), so it is no part of what a dataset must share
            "verify": _jsonable({k: v for k, v in asdict(Tolerances()).items() if k != "early_stop"}),
        }
        if self.label == "miqp":
            spec["miqp"] = _jsonable(asdict(MIQPSettings(time_limit=self.miqp_time_limit)))
        if self.label == "best":  # a key the other labels' specs lack: their datasets stay as they were
            from bookplace.policies.best_of import BestOfSettings

            spec["best"] = _jsonable(BestOfSettings().spec())
        return spec


def _jsonable(value: Any) -> Any:
    """A JSON round-trip-stable view (tuples become lists, numbers stay numbers)."""
    return json.loads(json.dumps(value, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


def plan(config: GenerationConfig, directory: str | Path) -> list[ShardJob]:
    """All shards of the dataset ``config`` describes (done or not), in seed order."""
    c = config
    return plan_shards(c.seed_start, c.n, c.shard_size, c.n_books, c.label, directory)


def solve_shard(job: ShardJob, miqp_time_limit: float = 60.0) -> tuple[str, int, float]:
    """Label a shard's seeds and write it atomically; returns (name, rows, seconds)."""
    start = time.perf_counter()
    seeds = range(job.first, job.first + job.count)
    rows = [label_instance(seed, job.n_books, job.label, miqp_time_limit) for seed in seeds]
    write_shard(job, rows)
    return job.name, len(rows), time.perf_counter() - start


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _run_jobs(config: GenerationConfig, todo: list[ShardJob]) -> Iterator[tuple[str, int, float]]:
    """The shards' results as they come; a Ray cluster is joined (or a private one started) now,
    before any progress is shown, so a cluster that cannot be reached is one message."""
    if config.backend == "ray":
        return _ray_results(config, todo, _join_ray(config))
    if config.jobs == 1:
        return (solve_shard(job, config.miqp_time_limit) for job in todo)
    from functools import partial

    from bookplace.workers import pool_map

    return pool_map(partial(solve_shard, miqp_time_limit=config.miqp_time_limit), todo, config.jobs)


def _join_ray(config: GenerationConfig) -> bool:
    """Join the cluster ``config`` names (or start a private one); whether this call started Ray."""
    from bookplace.cluster import join_ray

    return join_ray(config.ray_address, config.jobs)


def _ray_results(
    config: GenerationConfig, todo: list[ShardJob], started_here: bool
) -> Iterator[tuple[str, int, float]]:
    import ray

    try:
        remote = ray.remote(num_cpus=1)(solve_shard)
        pending = [remote.remote(job, config.miqp_time_limit) for job in todo]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        if started_here:
            ray.shutdown()


def generate(config: GenerationConfig, directory: str | Path) -> dict[str, Any]:
    """Generate (or resume) the dataset in ``directory``; returns a summary.

    Raises:
        DatasetMismatchError: ``directory`` holds a dataset generated with other settings.
    """
    from tqdm import tqdm

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    meta_path = directory / "meta.json"
    spec = config.spec()
    if meta_path.exists():
        check_spec(read_meta(directory)["spec"], spec, directory)
    meta = {
        "spec": spec,
        "n": config.n,
        "git_commit": _git_commit(),
        "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    write_atomically(meta_path, json.dumps(meta, indent=2))
    jobs = plan(config, directory)
    status = {j.name: shard_status(j) for j in jobs}
    corrupt = sorted(name for name, v in status.items() if v == "corrupt")
    pending = [j for j in jobs if status[j.name] != "done"]
    todo = pending if config.max_shards is None else pending[: config.max_shards]
    start = time.perf_counter()
    rows = 0
    results = _run_jobs(config, todo)  # a cluster is joined here, before the bar
    bar = tqdm(
        total=config.n,
        initial=config.n - sum(j.count for j in pending),
        disable=not config.progress,
        desc=f"labels ({config.label})",
        unit="inst",
    )
    with bar:
        for name, count, _ in results:
            status[name] = "done"
            rows += count
            bar.update(count)
    elapsed = time.perf_counter() - start
    done = sum(1 for v in status.values() if v == "done")
    return {
        "rows_written": rows,
        "seconds": elapsed,
        "rows_per_s": rows / elapsed if elapsed > 0 else 0.0,
        "shards_done": done,
        "shards_total": len(jobs),
        "complete": done == len(jobs),
        "corrupt_shards": corrupt,  # found on resume; labelled again unless max_shards stopped first
    }


def solved_training_set(
    directory: str | Path, size: int, n_books: int = 3, jobs: int = 1, label: str = "mpcc"
) -> Dataset:
    """The first ``size`` verified-successful rows (by seed) of a dataset in ``directory`` labelled
    by ``label`` (:data:`LABELS`; "mpcc", the paper's, by default).

    Data size counts solved training instances, as in the paper. Missing rows are labelled
    (resumably) until ``size`` solved ones exist: each round re-estimates the solved rate from what
    was labelled so far and asks for 15 % more rows than it predicts.
    """
    directory = Path(directory)
    have, rows, rate, shard = 0, 0, 0.6, 50
    for _ in range(10):
        if (directory / "meta.json").exists():
            shard = read_meta(directory)["spec"]["shard_size"]
            data = load(directory, allow_partial=True)
            have, rows = int(data["success"].sum()), len(data)
            rate = max(0.05, float(data["success"].mean())) if rows else rate
        if have >= size:
            break
        n = rows + int(np.ceil((size - have) / rate * 1.15 / shard) * shard)
        print(f"labelling training data in {directory}: {n} rows for {size} solved instances")
        generate(GenerationConfig(n=n, n_books=n_books, label=label, jobs=jobs, shard_size=shard), directory)
    try:
        train = load(directory, allow_partial=True).solved(size)
    except ValueError as e:  # ten rounds of labelling did not reach the count
        raise RuntimeError(f"{directory}: {e}") from None
    train.meta["directory"] = str(directory)
    return train
