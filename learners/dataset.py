"""Offline ground-truth data: solve many instances, store Θ, solutions, binaries and verdicts.

Collect (MIPLearn's first step): for each seed s, ``sample_instance(default_rng(s))``, label it,
and store one row: seed, Θ, the model solution x, the placement, the 130-vector of binaries
(:mod:`solvers.miqp` layout), objective, solver status and time, the verify verdict (success,
feasible, stable, violation kinds) and the pinned QP of the label (found, objective, time).

Labels: ``"mpcc"`` (default): the exact MPCC solved from the manual guess (IPOPT, tens of ms),
mapped to modes and first-match sections; ``"miqp"``: the full MIQP with SCIP (about 1 s with its
MPCC start, much more without). Which one gives feasible pinned QPs more often is measured in
benchmarks/miqp_results.md. ``"best"``: several starts (:mod:`policies.best_of`), each judged by
verify; the row holds the cheapest verified one, and its extra columns
(:data:`learners.labels.BEST_COLUMNS`) which start won and every start's verdict, objective and
time. Its spec has a ``"best"`` entry the others lack, so its datasets never mix with theirs.

Storage: a directory with ``meta.json`` (format version, generator / model / grid / solver
settings, seed range, shard size) and shards ``shard_<first seed>_<count>.npz``, each written to a
temporary file and renamed (``os.replace``), so a run killed midway resumes with no row lost or
duplicated: shard k always covers the same seeds. Loading a directory written with other
settings, or another format version, raises :class:`DatasetMismatchError`.

Integrity: each shard has a sidecar ``<shard>.json`` (its SHA-256, name, first seed and row count),
renamed into place just before the shard. Loading checks the checksum and that the shard's seeds
are the ones its name promises, and raises :class:`CorruptShardError` naming the file otherwise; a
resumed run reports such shards and labels them again. A shard without a sidecar (written before
sidecars existed) is checked by its seeds alone, and a resume records its sidecar.

Seeds: training data uses seeds from 0 upward; test sets start at ``bookshelf_env.TEST_SEED_OFFSET``
and a generated range may not cross it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import zipfile
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from bookshelf_env.generator import TEST_SEED_OFFSET
from learners.base import file_sha256
from learners.labels import BEST_COLUMNS, COLUMNS, LABEL_POLICIES, LABELS, columns_for, label_instance

# row making lives in learners.labels; the names stay importable from here
__all__ = ["BEST_COLUMNS", "COLUMNS", "LABEL_POLICIES", "LABELS", "columns_for", "label_instance"]

FORMAT_VERSION = 2  # 2: the MPCC label's multipliers lam_x, lam_g per row (primal-dual warm starts)
BACKENDS = ("process", "ray")


class DatasetMismatchError(ValueError):
    """A stored dataset was written with another format version or other settings."""


class CorruptShardError(DatasetMismatchError):
    """A stored shard is unreadable, fails its checksum or holds other seeds than its name says."""

    def __init__(self, path: Path, problem: str) -> None:
        super().__init__(
            f"corrupt dataset shard {path}: {problem} (re-run train.py generate on its directory to "
            "label it again)"
        )
        self.path = path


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
            from policies.best_of import BestOfSettings

            spec["best"] = _jsonable(BestOfSettings().spec())
        return spec


def _jsonable(value: Any) -> Any:
    """A JSON round-trip-stable view (tuples become lists, numbers stay numbers)."""
    return json.loads(json.dumps(value, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))


@dataclass(frozen=True)
class ShardJob:
    """One shard: seeds first .. first + count − 1."""

    first: int
    count: int
    n_books: int
    label: str
    miqp_time_limit: float
    directory: str

    @property
    def name(self) -> str:
        return f"shard_{self.first:08d}_{self.count:05d}.npz"

    @property
    def sidecar(self) -> str:
        return f"{self.name}.json"


def plan(config: GenerationConfig, directory: str | Path) -> list[ShardJob]:
    """All shards of the dataset (done or not), in seed order."""
    jobs = []
    for first in range(config.seed_start, config.seed_start + config.n, config.shard_size):
        count = min(config.shard_size, config.seed_start + config.n - first)
        jobs.append(
            ShardJob(first, count, config.n_books, config.label, config.miqp_time_limit, str(directory))
        )
    return jobs


def _sidecar_text(job: ShardJob, path: Path) -> str:
    """A shard's sidecar: what it holds and the SHA-256 of its bytes."""
    return json.dumps({"name": job.name, "first": job.first, "count": job.count, "sha256": file_sha256(path)})


def solve_shard(job: ShardJob) -> tuple[str, int, float]:
    """Label a shard's seeds and write it atomically; returns (name, rows, seconds)."""
    start = time.perf_counter()
    rows = [
        label_instance(seed, job.n_books, job.label, job.miqp_time_limit)
        for seed in range(job.first, job.first + job.count)
    ]
    arrays = {c: np.array([r[c] for r in rows]) for c in columns_for(job.label)}
    final = Path(job.directory) / job.name
    tmp = final.with_name(f".tmp-{os.getpid()}-{job.name}")
    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    # the sidecar goes first: a shard in place always has the sidecar of its own content
    _write_atomically(
        Path(job.directory) / job.sidecar,
        _sidecar_text(job, tmp),
    )
    os.replace(tmp, final)
    return job.name, len(rows), time.perf_counter() - start


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _read_sidecar(job: ShardJob) -> dict[str, Any] | None:
    """The shard's recorded checksum and seeds, or None if it has no sidecar (an older dataset)."""
    path = Path(job.directory) / job.sidecar
    if not path.exists():
        return None
    try:
        side = json.loads(path.read_text())
        ok = isinstance(side, dict) and isinstance(side.get("sha256"), str)
    except (OSError, ValueError):
        ok = False
    if not ok:
        raise CorruptShardError(path, "its sidecar is not the JSON object with a sha256 this code writes")
    if (side.get("name"), side.get("first"), side.get("count")) != (job.name, job.first, job.count):
        raise CorruptShardError(
            path,
            f"the sidecar describes {side.get('name')!r} (first seed {side.get('first')!r}, "
            f"{side.get('count')!r} rows), expected {job.name!r} (first seed {job.first}, {job.count} rows)",
        )
    return side


def read_shard(job: ShardJob) -> dict[str, np.ndarray]:
    """The columns of a stored shard, checked against its sidecar checksum and its name's seeds.

    Raises:
        CorruptShardError: the file fails its checksum, cannot be read, lacks columns or holds
            other seeds than ``job`` covers.
        FileNotFoundError: the shard does not exist.
    """
    path = Path(job.directory) / job.name
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist")
    wanted = columns_for(job.label)
    side = _read_sidecar(job)
    if side is not None:
        digest = file_sha256(path)
        if digest != side["sha256"]:
            raise CorruptShardError(
                path, f"its SHA-256 is {digest[:12]}…, the sidecar recorded {side['sha256'][:12]}…"
            )
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [c for c in wanted if c not in data.files]
            if missing:
                raise CorruptShardError(path, f"columns {missing} are missing")
            columns = {c: data[c] for c in wanted}
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as e:
        if isinstance(e, CorruptShardError):
            raise
        raise CorruptShardError(path, f"unreadable ({type(e).__name__}: {e})") from e
    want = np.arange(job.first, job.first + job.count)
    seeds = columns["seed"]
    if seeds.shape != want.shape or not np.array_equal(seeds, want):
        shown = f"{seeds[0]}..{seeds[-1]} ({len(seeds)} rows)" if seeds.size else "no rows"
        raise CorruptShardError(path, f"holds seeds {shown}, its name promises {job.first}..{want[-1]}")
    bad = [c for c in wanted if columns[c].shape[:1] != want.shape]
    if bad:
        raise CorruptShardError(path, f"columns {bad} do not have {job.count} rows")
    return columns


def _shard_status(job: ShardJob) -> str:
    """``"done"`` (present and intact), ``"missing"`` or ``"corrupt"``; records a missing sidecar."""
    path = Path(job.directory) / job.name
    if not path.exists():
        return "missing"
    try:
        side = _read_sidecar(job)
        read_shard(job)
    except CorruptShardError as e:
        print(f"dataset: {e}; labelling it again", file=sys.stderr)
        return "corrupt"
    if side is None:  # an older shard whose seeds check out: record its checksum from now on
        _write_atomically(
            Path(job.directory) / job.sidecar,
            _sidecar_text(job, path),
        )
    return "done"


# ---- the driver ----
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


def _format_error(where: Path, version: Any) -> DatasetMismatchError:
    return DatasetMismatchError(
        f"{where} has dataset format version {version!r}; this code reads version {FORMAT_VERSION} "
        "(version 2 added the MPCC multipliers lam_x, lam_g per row): regenerate it into a new "
        f"directory with `python train.py generate --n <rows> --out <new dir>` (do not reuse {where})"
    )


def read_meta(directory: Path) -> dict[str, Any]:
    """``directory/meta.json``, checked to be what :func:`generate` writes.

    Raises:
        FileNotFoundError: no meta.json.
        DatasetMismatchError: it is not JSON or lacks ``n`` or the spec's keys.
    """
    path = directory / "meta.json"
    if not path.exists():
        raise FileNotFoundError(f"{directory} holds no dataset (no meta.json)")
    try:
        meta = json.loads(path.read_text())
    except ValueError as e:
        raise DatasetMismatchError(
            f"{path} is not JSON ({e}): not a dataset train.py generate wrote"
        ) from None
    spec = meta.get("spec") if isinstance(meta, dict) else None
    if not isinstance(spec, dict):
        raise DatasetMismatchError(f"{path} has no 'spec' object: not a dataset train.py generate wrote")
    if spec.get("format_version") != FORMAT_VERSION:
        raise _format_error(directory, spec.get("format_version"))
    missing = [k for k in ("n_books", "label", "seed_start", "shard_size") if k not in spec]
    missing += ["n"] if "n" not in meta else []
    if missing:
        raise DatasetMismatchError(f"{path} lacks {missing}: not a dataset train.py generate wrote")
    return meta


def _check_spec(stored: dict[str, Any], wanted: dict[str, Any], where: Path) -> None:
    if stored.get("format_version") != wanted["format_version"]:
        raise _format_error(where, stored.get("format_version"))
    diff = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    if diff:
        details = "; ".join(f"{k}: stored {stored.get(k)!r} vs wanted {wanted.get(k)!r}" for k in diff)
        raise DatasetMismatchError(f"{where} was generated with other settings ({details})")


def _run_jobs(config: GenerationConfig, todo: list[ShardJob]) -> Iterator[tuple[str, int, float]]:
    if config.backend == "ray":
        try:
            import ray
        except ImportError as e:
            raise ImportError(
                "the ray backend needs Ray: pip install 'bookplace[cluster]' (or pip install ray)"
            ) from e
        started_here = not ray.is_initialized()
        address = config.ray_address or os.environ.get("RAY_ADDRESS")
        if started_here and address:  # a running cluster: num_cpus may not be given when joining one
            ray.init(address=address, log_to_driver=False)
        elif started_here:  # "local": a private instance, even when `ray start` runs on this machine
            # (ray.init() would join that cluster and then refuse num_cpus)
            ray.init(address="local", num_cpus=config.jobs, include_dashboard=False, log_to_driver=False)
        try:
            remote = ray.remote(num_cpus=1)(solve_shard)
            pending = [remote.remote(job) for job in todo]
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            if started_here:
                ray.shutdown()
        return
    if config.jobs == 1:
        for job in todo:
            yield solve_shard(job)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from learners.workers import die_with_parent

    ctx = multiprocessing.get_context("spawn")  # no forked casadi / pymunk state
    with ProcessPoolExecutor(
        max_workers=config.jobs, mp_context=ctx, initializer=die_with_parent, initargs=(os.getpid(),)
    ) as pool:
        futures = [pool.submit(solve_shard, job) for job in todo]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            for fut in futures:
                fut.cancel()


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
        _check_spec(read_meta(directory)["spec"], spec, directory)
    meta = {
        "spec": spec,
        "n": config.n,
        "git_commit": _git_commit(),
        "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    tmp = meta_path.with_name(".tmp-meta.json")
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, meta_path)
    jobs = plan(config, directory)
    status = {j.name: _shard_status(j) for j in jobs}
    corrupt = sorted(name for name, v in status.items() if v == "corrupt")
    pending = [j for j in jobs if status[j.name] != "done"]
    todo = pending if config.max_shards is None else pending[: config.max_shards]
    start = time.perf_counter()
    rows = 0
    bar = tqdm(
        total=config.n,
        initial=config.n - sum(j.count for j in pending),
        disable=not config.progress,
        desc=f"labels ({config.label})",
        unit="inst",
    )
    with bar:
        for name, count, _ in _run_jobs(config, todo):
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


@dataclass
class Dataset:
    """A loaded dataset: column arrays in seed order, and its meta."""

    columns: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns.get("seed", ()))

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def starts(self) -> tuple[str, ...]:
        """A best-labelled dataset's starts, the order of its ``start_*`` columns (else empty)."""
        return tuple(self.meta.get("spec", {}).get("best", {}).get("starts", ()))

    def solved(self, size: int | None = None) -> Any:
        """The first ``size`` (default: all) verify-successful rows by seed, as a training set.

        Returns a :class:`learners.base.ArrayData` with ``theta``, ``x``, ``binaries``, the MPCC
        multipliers ``lam_x``, ``lam_g`` and the rows' seeds in ``meta["seeds"]``; it holds fewer
        than ``size`` rows if the data has fewer.
        """
        from learners.base import ArrayData

        keep = np.flatnonzero(self["success"])[:size]
        return ArrayData(
            theta=self["theta"][keep],
            x=self["x"][keep],
            binaries=self["binaries"][keep],
            lam_x=self["lam_x"][keep],
            lam_g=self["lam_g"][keep],
            meta={"seeds": self["seed"][keep]},
        )


def load(
    directory: str | Path, expect: GenerationConfig | None = None, allow_partial: bool = False
) -> Dataset:
    """Load the shards of ``directory`` in seed order.

    Args:
        expect: if given, the stored spec must equal ``expect.spec()``.
        allow_partial: load the shards present even if some are missing.

    Raises:
        DatasetMismatchError: wrong format version, other settings, or missing shards.
        CorruptShardError: a shard fails its checksum, cannot be read or holds other seeds.
        FileNotFoundError: no meta.json.
    """
    directory = Path(directory)
    meta = read_meta(directory)
    spec = meta["spec"]
    if expect is not None:
        _check_spec(spec, expect.spec(), directory)
    try:
        cfg = GenerationConfig(
            n=meta["n"],
            n_books=spec["n_books"],
            label=spec["label"],
            seed_start=spec["seed_start"],
            shard_size=spec["shard_size"],
            progress=False,
        )
    except ValueError as e:
        raise DatasetMismatchError(
            f"{directory / 'meta.json'} holds settings that are refused: {e}"
        ) from None
    parts: dict[str, list[np.ndarray]] = {c: [] for c in columns_for(cfg.label)}
    missing = []
    for job in plan(cfg, directory):
        path = directory / job.name
        if not path.exists():
            missing.append(job.name)
            continue
        columns = read_shard(job)
        for c in parts:
            parts[c].append(columns[c])
    if missing and not allow_partial:
        raise DatasetMismatchError(
            f"{directory} is incomplete: {len(missing)} of {len(missing) + len(parts['seed'])} shards "
            "missing "
            f"(resume with train.py generate, or load(..., allow_partial=True))"
        )
    columns = {c: np.concatenate(v) if v else np.empty(0) for c, v in parts.items()}
    return Dataset(columns, meta)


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
    train = load(directory, allow_partial=True).solved(size)
    if len(train.theta) < size:
        raise RuntimeError(f"{directory} yields only {len(train.theta)} solved rows, fewer than {size}")
    train.meta["directory"] = str(directory)
    return train
