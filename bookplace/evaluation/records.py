"""Records of a sweep: one ``results.jsonl`` line per (method, data size, instance), with success
decided by ``bookshelf_env.verify``; reading them back (a torn last line is dropped), and matching
other runs' records to this run's instances (the best-known reference)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from bookplace.evaluation.tables import best_known
from bookshelf_env import Instance, Tolerances, verify
from learners.files import check_readable
from solvers.result import SolveResult


class InputError(ValueError):
    """A bad input file (Θ file, results.jsonl): reported as one line and exit 2."""


def record(
    method: str,
    size: int,
    seed: int,
    inst: Instance,
    result: SolveResult,
    solver: str,
    tolerances: Tolerances | None = None,
) -> dict:
    """One results.jsonl record, with success decided by verify (with ``tolerances``; None: v0's)."""
    verdict = verify(inst, result.placement, tolerances) if result.placement is not None else None
    return {
        "method": method,
        "data_size": size,
        "n_books": inst.n_books,
        "seed": seed,
        "theta": inst.theta.tolist(),
        "instance": inst.to_dict(),
        "placement": None if result.placement is None else np.asarray(result.placement).tolist(),
        "verified_success": bool(verdict is not None and verdict.success),
        "solver_success": bool(result.found),
        "any_candidate_claimed": bool(result.extras.get("any_claimed", result.found)),
        "fallback_used": bool(result.extras.get("fallback_used", False)),
        "fallback_stage": int(result.extras.get("fallback_stage", 0)),
        "solver_status": result.status,
        "objective": None if verdict is None else verdict.objective,
        "cost": None if verdict is None else verdict.cost,
        "solve_time_s": result.wall_time,
        "solver_time_s": result.solver_time,
        "trials": result.trials,
        "iterations": result.iterations,  # the solver's own (ADMM: its iterations, the paper's trials)
        "stop_on": result.extras.get("stop_on"),  # the candidate loop's rule: "solver" (paper's) or "verify"
        "solver": solver,
        "mpcc_strategy": result.extras.get("mpcc_strategy"),  # None for methods without an MPCC
        "time_split_s": result.extras.get("time_split"),
        "violations": [] if verdict is None else [str(v) for v in verdict.violations],
    }


def record_key(rec: dict) -> tuple:
    """(method, data size, seed, identity): what a resumed run matches records on."""
    return (rec["method"], rec["data_size"], rec["seed"], rec.get("identity"))


TIMING_KEYS = ("solve_time_s", "solver_time_s", "time_split_s")  # clock readings: differ run to run


def untimed(rec: dict) -> dict:
    """``rec`` without its clock readings (:data:`TIMING_KEYS`): what two runs of the same sweep,
    on any backend, must agree on exactly."""
    return {k: v for k, v in rec.items() if k not in TIMING_KEYS}


RECORD_KEYS = (
    "method", "data_size", "seed", "n_books", "theta", "verified_success", "solver_success", "solve_time_s"
)  # fmt: skip


def load_done(path: Path) -> dict[tuple, dict]:
    """Records already written, by (method, size, seed, identity); a torn last line is dropped.

    Raises:
        InputError: a line other than an unterminated last one is not a record.
    """
    done: dict[tuple, dict] = {}
    if not path.exists():
        return done
    if not path.is_file():
        raise InputError(f"{path} is not a file: it must be the records evaluate.py wrote")
    try:
        check_readable(path, MAX_RESULTS_BYTES, "a results.jsonl")
        text = path.read_text()
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise InputError(f"{path} cannot be read as records: {e}") from None
    lines = text.splitlines()
    for number, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            if number == len(lines) and not text.endswith("\n"):
                continue  # torn by a killed run
            raise InputError(f"{path} line {number} is not JSON ({e}): fix or delete the line") from None
        missing = [k for k in RECORD_KEYS if k not in rec] if isinstance(rec, dict) else list(RECORD_KEYS)
        if missing:
            raise InputError(f"{path} line {number} is not a result record: it lacks {missing}")
        problem = record_problem(rec)
        if problem:
            raise InputError(f"{path} line {number} is not a result record evaluate.py writes: {problem}")
        done[record_key(rec)] = rec
    return done


MAX_RESULTS_BYTES = 4 << 30  # a results.jsonl of 4 GiB is about a million records with their instances


def _number(v: Any, finite: bool = True) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and (not finite or math.isfinite(v))


def record_problem(rec: dict) -> str:
    """What makes ``rec`` not a record this code writes (wrong types, NaN, a misshapen Θ or placement),
    or ``""``: the summary and figures read these fields."""
    checks = [
        ("method", isinstance(rec["method"], str) and bool(rec["method"])),
        ("data_size", isinstance(rec["data_size"], int) and not isinstance(rec["data_size"], bool)),
        ("seed", isinstance(rec["seed"], int) and not isinstance(rec["seed"], bool)),
        ("verified_success", isinstance(rec["verified_success"], bool)),
        ("solver_success", isinstance(rec["solver_success"], bool)),
        ("solve_time_s", _number(rec["solve_time_s"]) and rec["solve_time_s"] >= 0),
    ]
    for key in ("objective", "cost"):
        if key in rec:
            checks.append((key, rec[key] is None or _number(rec[key])))
    if "trials" in rec:
        checks.append(("trials", isinstance(rec["trials"], int) and not isinstance(rec["trials"], bool)))
    for key in ("any_candidate_claimed", "fallback_used"):
        if key in rec:
            checks.append((key, isinstance(rec[key], bool)))
    n = rec.get("n_books", 3)
    if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
        return "bad n_books (an int >= 1)"
    if "theta" in rec:
        t = rec["theta"]
        ok = isinstance(t, list) and len(t) == 5 * n + 2 and all(_number(v) for v in t)
        checks.append((f"theta (5N + 2 = {5 * n + 2} finite numbers)", ok))
    if rec.get("placement") is not None:
        p = rec["placement"]
        ok = isinstance(p, list) and len(p) == n + 1
        ok = ok and all(isinstance(row, list) and len(row) == 3 and all(_number(v) for v in row) for row in p)
        checks.append((f"placement (None or {n + 1} rows of 3 finite numbers)", ok))
    if "instance" in rec:
        checks.append(("instance", isinstance(rec["instance"], dict)))
    bad = [name for name, ok in checks if not ok]
    return f"bad {', '.join(bad)}" if bad else ""


def reference_records(folders: tuple[Path, ...], records: list[dict]) -> list[dict]:
    """The records of the ``folders``' results.jsonl on the instances of ``records``: matched on N,
    seed and Θ (so another test set never counts) and on the env whose verifier judged them (a
    looser verifier's success is not a best known for a stricter one).

    Raises:
        InputError: a folder without results.jsonl.
    """
    from bookshelf_env import ENV_ID

    def env(r: dict) -> str:
        return r.get("env", ENV_ID)  # records before the env field were judged by v0's verifier

    seen = {(r["n_books"], r["seed"]): (r["theta"], env(r)) for r in records}
    same: list[dict] = []
    for folder in folders:
        path = Path(folder) / "results.jsonl"
        if not path.exists():
            raise InputError(f"--reference {folder}: no results.jsonl there (an evaluate.py --out folder)")
        same += [
            r for r in load_done(path).values() if seen.get((r["n_books"], r["seed"])) == (r["theta"], env(r))
        ]
    return same


def reference_objectives(folders: tuple[Path, ...], records: list[dict]) -> dict[int, float]:
    """seed -> the lowest verified objective of :func:`reference_records`."""
    return {seed: best for (_, seed), best in best_known(reference_records(folders, records)).items()}
