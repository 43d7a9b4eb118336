"""Records of a sweep: one ``results.jsonl`` line per (method, data size, instance), with success
decided by ``bookshelf_env.verify``; reading them back (a torn last line is dropped), and matching
other runs' records to this run's instances (the best-known reference)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bookplace.evaluation.tables import best_known
from bookshelf_env import Instance, Tolerances, verify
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


RECORD_KEYS = ("method", "data_size", "seed", "verified_success", "solver_success", "solve_time_s")


def load_done(path: Path) -> dict[tuple, dict]:
    """Records already written, by (method, size, seed, identity); a torn last line is dropped.

    Raises:
        InputError: a line other than an unterminated last one is not a record.
    """
    done: dict[tuple, dict] = {}
    if not path.exists():
        return done
    text = path.read_text()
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
        done[record_key(rec)] = rec
    return done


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
