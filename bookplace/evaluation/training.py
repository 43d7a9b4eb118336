"""The training side of a sweep's data-driven methods: where their labelled data are cached, and the
learner artifact a sweep was handed (``--learner-path``)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from bookplace.evaluation.config import EvalConfig
from bookplace.evaluation.records import InputError
from bookplace.policies.registry import learner_artifact


def training_dir(args: EvalConfig) -> Path:
    """Where the training data of N and ``--label`` are cached (``<data-dir>/n3_mpcc``, ...)."""
    return args.data_dir / f"n{args.n_books}_{args.label}"


def training_data(args: EvalConfig, size: int):
    """The first ``size`` solved rows of the cached dataset of N and ``--label`` (labelled on demand)."""
    from bookplace.collect import solved_training_set

    return solved_training_set(training_dir(args), size, args.n_books, args.jobs, args.label)


# per process: (dataset folder, size, its files' sizes and times) -> fingerprint
_FINGERPRINTS: dict[tuple[Any, ...], str] = {}


def training_fingerprint(args: EvalConfig, size: int) -> str:
    """A SHA-256 of the first ``size`` solved training rows as stored: the dataset's spec and the
    bytes of every shard up to the one holding the last of those rows (labelled first, when
    missing). Appending rows for a larger size leaves it as it is; an edited, relabelled or foreign
    shard among them changes it.

    Raises:
        learners.dataset.DatasetMismatchError: the stored data fail their own checks.
    """
    from learners.base import file_sha256
    from learners.dataset import meta_plan, read_meta

    directory = training_dir(args)
    last = int(training_data(args, size).meta["seeds"][-1])  # labels on demand, so before the key
    stats = tuple((p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(directory.iterdir()))
    key = (str(directory.resolve()), size, stats)
    if key not in _FINGERPRINTS:
        meta = read_meta(directory)
        h = hashlib.sha256(json.dumps(meta["spec"], sort_keys=True).encode())
        for job in meta_plan(meta, directory):
            if job.first > last:
                break
            h.update(f"{job.name}:{file_sha256(directory / job.name)}".encode())
        _FINGERPRINTS[key] = h.hexdigest()
    return _FINGERPRINTS[key]


def theta_file_sha256(args: EvalConfig) -> str | None:
    """The SHA-256 of ``--theta-file``'s bytes (None without one): its contents decide the instances."""
    from learners.base import file_sha256

    return None if args.theta_file is None else file_sha256(args.theta_file)


def artifact_meta(args: EvalConfig) -> dict[str, Any]:
    """The meta.json of ``--learner-path`` (its data size and checksum).

    Raises:
        InputError: the folder holds no readable learner artifact.
    """
    from learners.base import META_FILE

    path = args.learner_path / META_FILE
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(
            f"--learner-path {args.learner_path} holds no readable learner artifact ({e}); expected the "
            "folder train.py fit --out wrote (meta.json and arrays.npz)"
        ) from None
    if not isinstance(meta, dict) or not isinstance(meta.get("data_size"), int):
        raise InputError(f"--learner-path: {path} is not a learner artifact's meta (no integer data_size)")
    return meta


def trained_learner(args: EvalConfig, method: str):
    """The ``--learner-path`` artifact loaded for ``method``, checked to fit it and N.

    Raises:
        InputError: no artifact there, or one of another learner kind, N or candidate setting.
    """
    from learners.base import ArtifactError

    try:
        return learner_artifact(method, args.learner_path, args.n_books)
    except (ArtifactError, FileNotFoundError) as e:
        raise InputError(f"--learner-path: {e} (--methods {method}, --n-books {args.n_books})") from None
