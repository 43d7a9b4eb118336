"""The test instances of a sweep: generated from fixed seeds (``TEST_SEED_OFFSET + seed + i``) by the
run's test distribution (``bookshelf_env.distributions``; the paper's by default), or rebuilt from
the Θ rows of a file (the row index is the seed)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bookplace.evaluation.config import EvalConfig
from bookplace.evaluation.records import InputError
from bookshelf_env import TEST_SEED_OFFSET, Instance, sample_instance
from bookshelf_env.distributions import test_distribution


def test_set(args: EvalConfig) -> list[tuple[int, Instance]]:
    """(seed, instance) pairs: drawn from the run's distribution at fixed seeds, or rebuilt from a Θ
    file (seed = row; the paper's shelf)."""
    cfg = test_distribution(args.distribution).config(args.n_books)
    if args.theta_file is not None:
        thetas = load_thetas(args.theta_file, args.n_books)
        out = []
        for i, t in enumerate(thetas[: args.n_test]):
            try:
                out.append((i, Instance.from_theta(t, cfg.resolved_shelf)))
            except ValueError as e:
                raise InputError(f"{args.theta_file} row {i} is not a valid Θ: {e}") from None
        return out
    seeds = [TEST_SEED_OFFSET + args.seed + i for i in range(args.n_test)]
    desc = "test set" if args.distribution == "paper" else f"test set ({args.distribution})"
    return [(s, sample_instance(np.random.default_rng(s), cfg)) for s in tqdm(seeds, desc=desc)]


def load_thetas(path: Path, n_books: int | None = None) -> np.ndarray:
    """Θ vectors, one per row, from .npy, .json (list of lists) or .csv.

    Raises:
        InputError: the file is missing, unreadable, not numbers, not finite, or its rows are not
            5N + 2 long (for ``n_books`` = N if given).
    """
    if path.suffix not in (".npy", ".json", ".csv"):
        raise InputError(f"--theta-file must be .npy, .json or .csv, got {path}")
    try:
        if path.suffix == ".npy":
            thetas = np.asarray(np.load(path, allow_pickle=False), dtype=float)
        elif path.suffix == ".json":
            thetas = np.array(json.loads(path.read_text()), dtype=float)
        else:
            thetas = np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError, TypeError, EOFError) as e:  # missing, empty, bad JSON/CSV/npy, ragged
        raise InputError(f"--theta-file {path} cannot be read as rows of numbers: {e}") from None
    if thetas.ndim != 2 or (thetas.shape[1] - 2) % 5 or thetas.shape[1] < 7:
        raise InputError(f"--theta-file {path} must hold rows of 5N + 2 numbers, got shape {thetas.shape}")
    if n_books is not None and thetas.shape[1] != 5 * n_books + 2:
        raise InputError(
            f"--theta-file {path} has rows of {thetas.shape[1]} numbers; --n-books {n_books} needs "
            f"{5 * n_books + 2}"
        )
    bad = np.flatnonzero(~np.isfinite(thetas).all(axis=1))
    if bad.size:
        raise InputError(f"--theta-file {path} row {bad[0]} holds a non-finite value (NaN or inf)")
    return thetas
