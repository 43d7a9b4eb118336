"""The training side of a sweep's data-driven methods: where their labelled data are cached, and the
learner artifact a sweep was handed (``--learner-path``)."""

from __future__ import annotations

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
