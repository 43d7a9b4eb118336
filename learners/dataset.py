"""Offline ground-truth data, stored: shards of labelled rows, their sidecars and the dataset's meta.

A row (:data:`COLUMNS`) is one labelled instance: seed, Θ, the model solution x and the MPCC
multipliers, the placement, the 130-vector of binaries (:mod:`solvers.miqp` layout), objective,
solver status and time, the verify verdict (success, feasible, stable, violation kinds) and the
pinned QP of the label (found, objective, time); label ``"best"`` adds :data:`BEST_COLUMNS`. Rows are
made by :mod:`bookplace.collect` (``train.py generate``), which runs the label policies; this module
only stores and loads them (MIPLearn's collect and its storage, kept apart).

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
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from learners.base import file_sha256
from learners.files import replacing, write_atomically

FORMAT_VERSION = 2  # 2: the MPCC label's multipliers lam_x, lam_g per row (primal-dual warm starts)
LABELS = ("mpcc", "miqp", "best")  # the label sources bookplace.collect knows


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


COLUMNS = (
    "seed",
    "theta",
    "x",
    "lam_x",
    "lam_g",
    "placement",
    "binaries",
    "objective",
    "found",
    "status",
    "solve_time",
    "success",
    "feasible",
    "stable",
    "violations",
    "pinned_found",
    "pinned_objective",
    "pinned_time",
)
# label "best" only: which start won, and per start (in the spec's "best"]["starts"] order) verify's
# verdict, the objective (px², NaN without a placement), the solver's claim, whether the start's
# safety net (the constructive placement) answered, and its wall clock in s including the verify
BEST_COLUMNS = (
    "label_start",
    "start_success",
    "start_objective",
    "start_found",
    "start_fallback",
    "start_time",
)


def columns_for(label: str) -> tuple[str, ...]:
    """The columns every shard of a ``label`` dataset holds."""
    if label not in LABELS:
        raise ValueError(f"unknown label {label!r}; known: {LABELS}")
    return COLUMNS + BEST_COLUMNS if label == "best" else COLUMNS


@dataclass(frozen=True)
class ShardJob:
    """One shard: seeds first .. first + count − 1."""

    first: int
    count: int
    n_books: int
    label: str
    directory: str

    @property
    def name(self) -> str:
        return f"shard_{self.first:08d}_{self.count:05d}.npz"

    @property
    def sidecar(self) -> str:
        return f"{self.name}.json"


def plan_shards(
    seed_start: int, n: int, shard_size: int, n_books: int, label: str, directory: str | Path
) -> list[ShardJob]:
    """All shards of a dataset of seeds ``seed_start .. seed_start + n − 1`` (done or not), in seed order."""
    jobs = []
    for first in range(seed_start, seed_start + n, shard_size):
        count = min(shard_size, seed_start + n - first)
        jobs.append(ShardJob(first, count, n_books, label, str(directory)))
    return jobs


def write_shard(job: ShardJob, rows: list[dict[str, Any]]) -> None:
    """Write the labelled ``rows`` of ``job`` atomically: a temporary file, its sidecar, then the rename."""
    arrays = {c: np.array([r[c] for r in rows]) for c in columns_for(job.label)}
    with replacing(Path(job.directory) / job.name) as (fh, tmp):
        np.savez(fh, **arrays)
        fh.flush()
        # the sidecar goes first: a shard in place always has the sidecar of its own content
        write_atomically(Path(job.directory) / job.sidecar, _sidecar_text(job, tmp))


def meta_plan(meta: dict[str, Any], directory: str | Path) -> list[ShardJob]:
    """The shards a dataset's ``meta.json`` (:func:`read_meta`) promises.

    Raises:
        DatasetMismatchError: its seed range, shard size, N or label are not ones this code writes.
    """
    spec, n = meta["spec"], meta["n"]
    checks = {
        "n": (n, isinstance(n, int) and n >= 1),
        "n_books": (spec["n_books"], isinstance(spec["n_books"], int) and spec["n_books"] >= 1),
        "seed_start": (spec["seed_start"], isinstance(spec["seed_start"], int) and spec["seed_start"] >= 0),
        "shard_size": (spec["shard_size"], isinstance(spec["shard_size"], int) and spec["shard_size"] >= 1),
        "label": (spec["label"], spec["label"] in LABELS),
    }
    bad = {k: v for k, (v, ok) in checks.items() if not ok}
    if bad:
        raise DatasetMismatchError(f"{Path(directory) / 'meta.json'} holds settings that are refused: {bad}")
    return plan_shards(spec["seed_start"], n, spec["shard_size"], spec["n_books"], spec["label"], directory)


def _sidecar_text(job: ShardJob, path: Path) -> str:
    """A shard's sidecar: what it holds and the SHA-256 of its bytes."""
    return json.dumps({"name": job.name, "first": job.first, "count": job.count, "sha256": file_sha256(path)})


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


def shard_status(job: ShardJob) -> str:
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
        write_atomically(
            Path(job.directory) / job.sidecar,
            _sidecar_text(job, path),
        )
    return "done"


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


def check_spec(stored: dict[str, Any], wanted: dict[str, Any], where: Path) -> None:
    if stored.get("format_version") != wanted["format_version"]:
        raise _format_error(where, stored.get("format_version"))
    diff = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    if diff:
        details = "; ".join(f"{k}: stored {stored.get(k)!r} vs wanted {wanted.get(k)!r}" for k in diff)
        raise DatasetMismatchError(f"{where} was generated with other settings ({details})")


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
        multipliers ``lam_x``, ``lam_g`` and the rows' seeds in ``meta["seeds"]``.

        Raises:
            ValueError: the data has fewer than ``size`` verify-successful rows (label more with
                ``train.py generate --n``, or ask for fewer).
        """
        from learners.base import ArrayData

        solved = np.flatnonzero(self["success"])
        if size is not None and len(solved) < size:
            raise ValueError(
                f"the dataset has {len(solved)} verify-successful rows of {len(self)}, fewer than the "
                f"{size} asked for: label more (train.py generate --n) or ask for fewer"
            )
        keep = solved[:size]
        return ArrayData(
            theta=self["theta"][keep],
            x=self["x"][keep],
            binaries=self["binaries"][keep],
            lam_x=self["lam_x"][keep],
            lam_g=self["lam_g"][keep],
            meta={"seeds": self["seed"][keep]},
        )


def load(directory: str | Path, expect: Any = None, allow_partial: bool = False) -> Dataset:
    """Load the shards of ``directory`` in seed order.

    Args:
        expect: if given (a :class:`bookplace.collect.GenerationConfig`, or anything with ``spec()``),
            the stored spec must equal ``expect.spec()``.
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
        check_spec(spec, expect.spec(), directory)
    parts: dict[str, list[np.ndarray]] = {c: [] for c in columns_for(spec["label"])}
    missing = []
    for job in meta_plan(meta, directory):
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
