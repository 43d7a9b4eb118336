"""The shipped best-known reference: per test instance of a standard test set, the lowest verified
objective found once by the strongest routes, so the summary's gap column does not depend on which
methods share a run.

A standard test set is the sweep's default: seeds ``TEST_SEED_OFFSET + i`` for i < 400 at N = 3,
judged by BookPlace-v0's verifier. ``data/best_known_n<N>.json`` holds, per seed, Θ (6 decimals),
the verified objective and cost (px²), the method that found it and its placement, and the file's
provenance (the methods, their data, the commit and the date). A run's records use it when every
record is covered (:meth:`BestKnownReference.covers`: same N, seed, Θ within 1e-5 and env); other
test sets fall back to the best in the run itself, and the column's name says which.

Rebuild (after ``evaluate.py`` runs of the strongest routes into FOLDER on the standard test set;
:mod:`bookplace.commands.best_known`):

    python -m bookplace.commands.best_known FOLDER [FOLDER ...] --n-books 3 --note "what data"
"""

from __future__ import annotations

import json
import subprocess
import time
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from bookshelf_env import ENV_ID, TEST_SEED_OFFSET

FORMAT = "bookplace best-known reference 1"
THETA_ATOL = 1e-5  # Θ is stored to 6 decimals; an instance matches within this


@dataclass(frozen=True)
class BestKnownReference:
    """Per seed, the best known verified objective [px²] of one standard test set, with its provenance."""

    n_books: int
    env: str  # the env whose verifier judged every entry
    objectives: dict[int, float]  # seed -> the lowest verified objective, px² (constant dropped)
    thetas: dict[int, np.ndarray]  # seed -> Θ, to match a record's instance
    provenance: dict[str, Any]  # methods, data, commit, date, command
    path: str = ""  # where it was read from

    def __post_init__(self) -> None:
        if set(self.objectives) != set(self.thetas):
            raise ValueError("BestKnownReference: objectives and thetas must have the same seeds")
        if not all(np.isfinite(v) for v in self.objectives.values()):
            raise ValueError("BestKnownReference: every objective must be finite")

    def covers(self, records: Sequence[dict]) -> bool:
        """Whether every record is one of this set's instances: N, seed, Θ (within
        :data:`THETA_ATOL`) and the env whose verifier judged it."""
        for r in records:
            theta = self.thetas.get(int(r["seed"]))
            if (
                theta is None
                or int(r.get("n_books", -1)) != self.n_books
                or r.get("env", ENV_ID) != self.env
                or "theta" not in r
                or len(r["theta"]) != len(theta)
                or not np.allclose(r["theta"], theta, rtol=0, atol=THETA_ATOL)
            ):
                return False
        return bool(records)

    @property
    def label(self) -> str:
        """A short name for the column header and the report."""
        routes = len(self.provenance.get("methods", []))
        name, date = Path(self.path).name or "shipped", self.provenance.get("date", "?")
        return f"{name}: the cheapest verified of {routes} routes, {date}"


def shipped_path(n_books: int) -> Path:
    """Where the package keeps the reference of N (it may not exist)."""
    return Path(str(resources.files("bookplace.evaluation") / "data" / f"best_known_n{n_books}.json"))


def read_reference(path: Path) -> BestKnownReference:
    """A reference file written by :func:`write_reference`.

    Raises:
        ValueError: not such a file.
    """
    try:
        blob = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{path} is not a readable best-known reference: {e}") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise ValueError(f"{path} is not a best-known reference (format {FORMAT!r})")
    entries = blob["instances"]
    return BestKnownReference(
        n_books=int(blob["n_books"]),
        env=str(blob["env"]),
        objectives={int(e["seed"]): float(e["objective"]) for e in entries},
        thetas={int(e["seed"]): np.asarray(e["theta"], dtype=float) for e in entries},
        provenance=dict(blob["provenance"]),
        path=str(path),
    )


def shipped_reference(n_books: int) -> BestKnownReference | None:
    """The package's reference of N, or None when it ships none."""
    path = shipped_path(n_books)
    return read_reference(path) if path.exists() else None


def build_reference(records: Sequence[dict], n_books: int, note: str = "") -> dict[str, Any]:
    """The JSON of a reference from evaluate.py records of the standard test set at N: per seed
    the verified record with the lowest objective (its method, objective, cost, placement).

    Raises:
        ValueError: records of another N or env, or of seeds outside the standard set.
    """
    best: dict[int, dict] = {}
    methods: dict[str, set[int]] = {}
    for r in records:
        if int(r["n_books"]) != n_books or r.get("env", ENV_ID) != ENV_ID:
            raise ValueError(
                f"record of {r['method']} seed {r['seed']}: not N = {n_books} judged by {ENV_ID}"
            )
        if int(r["seed"]) < TEST_SEED_OFFSET:
            raise ValueError(f"seed {r['seed']} is not a test seed (TEST_SEED_OFFSET = {TEST_SEED_OFFSET})")
        methods.setdefault(r["method"], set()).add(r.get("data_size", 0))
        if r["verified_success"] and r.get("objective") is not None:
            seed = int(r["seed"])
            if seed not in best or r["objective"] < best[seed]["objective"]:
                best[seed] = r
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=False)
    wins: dict[str, int] = {}
    for r in best.values():
        wins[r["method"]] = wins.get(r["method"], 0) + 1
    return {
        "format": FORMAT,
        "n_books": n_books,
        "env": ENV_ID,
        "objective": "verify(instance, placement).objective of the cheapest verified placement, px² "
        "(the paper's f, constant dropped); cost: its squared displacement, px²",
        "provenance": {
            "methods": sorted(methods),
            "data_sizes": {m: sorted(s) for m, s in sorted(methods.items())},
            "wins": dict(sorted(wins.items())),
            "commit": commit.stdout.strip() or "unknown",
            "date": time.strftime("%Y-%m-%d", time.gmtime()),
            "note": note,
        },
        "instances": [
            {
                "seed": seed,
                "theta": [round(float(t), 6) for t in r["theta"]],
                "objective": float(r["objective"]),
                "cost": float(r["cost"]),
                "method": r["method"],
                "placement": [[float(f"{v:.12g}") for v in row] for row in r["placement"]],
            }
            for seed, r in sorted(best.items())
        ],
    }


def write_reference(records: Sequence[dict], n_books: int, path: Path, note: str = "") -> Path:
    """:func:`build_reference` written to ``path`` as JSON; returns ``path``."""
    blob = build_reference(records, n_books, note)
    Path(path).write_text(json.dumps(blob, separators=(",", ":")) + "\n")
    return Path(path)
