"""The tables of an evaluation run: ``summary.md`` and ``summary.csv`` beside ``results.jsonl``.

Every success rate comes with its Wilson 95 % confidence interval (:func:`wilson_interval`); with
n = 20 test instances an interval spans about ±20 points, with n = 400 about ±4. The paper's Table I
figures (:mod:`bookplace.policies.paper`, its solver's *claim*, N = 3 only) sit beside ours. Times
are milliseconds (online wall clock). The figures are :mod:`bookplace.evaluation.figures`'.

The gap column is to a best known that does not depend on which methods share the run: on a
standard test set the shipped reference (:mod:`bookplace.evaluation.reference`), else the best in
the run itself; the column's name says which. ``summary.md`` holds the compact table
(:data:`COMPACT_FIELDS`: the paper's columns and ours that matter), ``summary.csv`` every column.

A record is a ``results.jsonl`` line (:func:`bookplace.evaluation.records.record`); only its
``method``, ``data_size``, ``seed``, ``verified_success``, ``solver_success``, ``solve_time_s`` and,
for averages, ``objective``, ``cost`` and ``trials`` are read (and ``n_books``, ``theta`` and
``env`` to match the shipped reference).
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bookplace.evaluation.reference import shipped_reference
from bookplace.policies.registry import available_policies, policy_spec

Z95 = 1.959963984540054  # two-sided 95 % normal quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial rate (95 % by default), as fractions in [0, 1].

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n successes.

    Raises:
        ValueError: n < 1 or successes outside 0..n.
    """
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"a Wilson interval needs n >= 1 and 0 <= successes <= n, got {successes} of {n}")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def _ci(successes: int, n: int) -> str:
    lo, hi = wilson_interval(successes, n)
    return f"[{lo:.1%}, {hi:.1%}]"


# ---- the paper's figures -------------------------------------------------------------------------


@dataclass(frozen=True)
class PaperPoint:
    """One of the paper's Table I rows, parsed: its claimed success and average time."""

    method: str
    data_size: int
    success: float | None  # fraction; None when the paper gives none
    upper_bound: bool  # the paper says "<" (e.g. "<1%"): success is a bound, not a value
    avg_time_ms: float | None


def _percent(text: str) -> tuple[float | None, bool]:
    match = re.fullmatch(r"\s*(<)?\s*([0-9.]+)\s*%\s*", text or "")
    return (None, False) if match is None else (float(match.group(2)) / 100, match.group(1) is not None)


def _milliseconds(text: str) -> float | None:
    match = re.fullmatch(r"\s*([0-9.]+)\s*(ms|s)\s*", text or "")
    if match is None:
        return None
    return float(match.group(1)) * (1.0 if match.group(2) == "ms" else 1e3)


def paper_points(methods: Sequence[str], n_books: int = 3) -> list[PaperPoint]:
    """The paper's rows of ``methods`` (none for N ≠ 3: Table I is for N = 3)."""
    if n_books != 3:
        return []
    known = set(available_policies())
    out = []
    for m in methods:
        if m not in known:
            continue
        for size, row in sorted(policy_spec(m).paper.items()):
            success, bound = _percent(row[0])
            out.append(PaperPoint(m, int(size), success, bound, _milliseconds(row[1])))
    return out


# ---- the table ------------------------------------------------------------------------------------

# (csv column, markdown header); times in ms, objective and cost in px²
SUMMARY_FIELDS: tuple[tuple[str, str], ...] = (
    ("method", "method"),
    ("data_size", "data"),
    ("n", "n"),
    ("verified_success", "verified success"),
    ("verified_ci95", "verified 95% CI"),
    ("solver_success", "solver-claimed (returned)"),
    ("solver_ci95", "95% CI"),
    ("any_candidate_claimed", "solver-claimed (any candidate, the paper's rule)"),
    ("any_candidate_ci95", "95% CI"),
    ("fallback_used", "fallback used"),
    ("avg_time_ms", "avg time [ms]"),
    ("median_time_ms", "median time [ms]"),
    ("p99_time_ms", "p99 time [ms]"),
    ("max_time_ms", "max time [ms]"),
    ("avg_objective", "avg obj [px²]"),
    ("avg_cost", "avg cost [px²]"),
    ("avg_gap", "avg gap to best known"),
    ("gap_reference", "gap reference"),
    ("avg_trials", "avg trials"),
    ("solver", "solver"),
    ("paper_success", "paper: success"),
    ("paper_avg_time", "avg time"),
    ("paper_max_time", "max time"),
    ("paper_avg_objective", "avg obj"),
    ("paper_avg_trials", "trials"),
)
SUMMARY_COLUMNS = [c for c, _ in SUMMARY_FIELDS]

# summary.md's compact table: (header, the csv columns shown in the cell, joined by " / ")
COMPACT_FIELDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("method", ("method",)),
    ("data", ("data_size",)),
    ("n", ("n",)),
    ("verified success [95% CI]", ("verified_success", "verified_ci95")),
    ("claimed (paper's rule)", ("any_candidate_claimed",)),
    ("avg / max time [ms]", ("avg_time_ms", "max_time_ms")),
    ("avg obj [px²]", ("avg_objective",)),
    ("avg gap", ("avg_gap",)),  # the header names the reference (gap_header)
    ("trials", ("avg_trials",)),
    ("fallback", ("fallback_used",)),
    ("paper: success", ("paper_success",)),
    ("paper: avg / max time", ("paper_avg_time", "paper_max_time")),
    ("paper: avg obj", ("paper_avg_objective",)),
    ("paper: trials", ("paper_avg_trials",)),
)
SHIPPED, IN_RUN = "shipped best known", "best in this run"


def _order(method: str, order: list[str]) -> tuple[int, str]:
    return (order.index(method) if method in order else len(order), method)


def method_groups(records: list[dict]) -> list[tuple[str, int, list[dict]]]:
    """(method, data size, its records) in the registry's order, then by size."""
    order = available_policies()
    by: dict[tuple[str, int], list[dict]] = {}
    for r in records:
        by.setdefault((r["method"], r["data_size"]), []).append(r)
    keys = sorted(by, key=lambda k: (*_order(k[0], order), k[1]))
    return [(m, s, by[(m, s)]) for m, s in keys]


def best_known(
    records: list[dict], reference: Mapping[int, float] | None = None, n_books: int = 3
) -> dict[tuple[int, int], float]:
    """The lowest verified objective per (N, seed) over ``records`` (every method and size) and
    ``reference`` (seed -> objective at N = ``n_books``: labels from several starts, a long exact
    solve)."""
    best = {(n_books, int(k)): float(v) for k, v in (reference or {}).items() if np.isfinite(v)}
    for r in records:
        if r["verified_success"] and r.get("objective") is not None:
            key = _seed_key(r, n_books)
            best[key] = min(best.get(key, np.inf), float(r["objective"]))
    return best


def _seed_key(record: dict, n_books: int) -> tuple[int, int]:
    return int(record.get("n_books", n_books)), int(record["seed"])


def objective_gap(objective: float, best: float) -> float:
    """The relative gap of a verified objective to the best known, (f − f*) / |f*| (MIP solvers'
    convention; f* < 0 here, as f = displacement cost − Σ‖c‖² − …: 1 % is ≈ 85 px² of cost at N = 3)."""
    return (objective - best) / max(abs(best), 1e-9)


def gap_reference(
    records: list[dict], n_books: int = 3, reference: Mapping[int, float] | None = None, shipped: bool = True
) -> tuple[dict[tuple[int, int], float], str]:
    """(best known per (N, seed), what it is). When the package ships a reference of N that covers
    every record (:meth:`~bookplace.evaluation.reference.BestKnownReference.covers`) and ``shipped``,
    it is that reference (lowered where ``reference``, the --reference runs, found better): the same
    whatever methods share the run. Otherwise :func:`best_known` of ``records`` and ``reference``."""
    ref = shipped_reference(n_books) if shipped else None
    extra = " and --reference" if reference else ""
    if ref is not None and ref.covers(records):
        best = {(n_books, s): f for s, f in ref.objectives.items()}
        for seed, f in (reference or {}).items():
            if np.isfinite(f):
                key = (n_books, int(seed))
                best[key] = min(best.get(key, np.inf), float(f))
        return best, SHIPPED + extra
    return best_known(records, reference, n_books), IN_RUN + extra


def gap_header(rows: list[dict]) -> str:
    """The gap column's name, saying what the best known is."""
    what = rows[0]["gap_reference"] if rows else IN_RUN
    return f"avg gap to {what}"


def summarise(
    records: list[dict], n_books: int = 3, reference: Mapping[int, float] | None = None, shipped: bool = True
) -> list[dict]:
    """One row per (method, data size). Times, objective, gap and trials are over verified successes;
    the gap is to :func:`gap_reference` (the shipped reference on a standard test set, else the
    best known of all ``records`` and ``reference``)."""
    order = available_policies()
    best, what = gap_reference(records, n_books, reference, shipped)
    # the paper's figures sit beside its own distribution only (a Θ file's rows: as before)
    paper_set = all(r.get("distribution") in (None, "paper@v1") for r in records)
    rows = []
    for method, size, recs in method_groups(records):
        ok = [r for r in recs if r["verified_success"]]
        n = len(recs)
        claimed = sum(bool(r["solver_success"]) for r in recs)
        # the paper's rule; records written before this column have the returned candidate's claim
        anyc = sum(bool(r.get("any_candidate_claimed", r["solver_success"])) for r in recs)
        table = policy_spec(method).paper if method in order and n_books == 3 and paper_set else {}
        paper = table.get(size, ("",) * 5)
        times = [r["solve_time_s"] * 1e3 for r in ok]

        def stat(values: list[float], fn: Any, fmt: str) -> str:
            return format(fn(values), fmt) if values else "/"

        rows.append(
            {
                "method": method,
                "data_size": size,
                "n": n,
                "verified_success": f"{len(ok) / n:.2%}",
                "verified_ci95": _ci(len(ok), n),
                "solver_success": f"{claimed / n:.2%}",
                "solver_ci95": _ci(claimed, n),
                "any_candidate_claimed": f"{anyc / n:.2%}",
                "any_candidate_ci95": _ci(anyc, n),
                "fallback_used": f"{np.mean([r.get('fallback_used', False) for r in recs]):.2%}",
                "avg_time_ms": stat(times, np.mean, ".1f"),
                "median_time_ms": stat(times, np.median, ".1f"),
                "p99_time_ms": stat(times, lambda v: np.percentile(v, 99), ".1f"),
                "max_time_ms": stat(times, np.max, ".1f"),
                "avg_objective": stat([r["objective"] for r in ok], np.mean, ".0f"),
                "avg_cost": stat([r["cost"] for r in ok], np.mean, ".0f"),
                "avg_gap": stat(
                    [objective_gap(r["objective"], best[_seed_key(r, n_books)]) for r in ok], np.mean, ".2%"
                ),
                "gap_reference": what,
                "avg_trials": stat([r["trials"] for r in ok], np.mean, ".2f"),
                "solver": recs[0].get("solver", ""),
                "paper_success": paper[0],
                "paper_avg_time": paper[1],
                "paper_max_time": paper[2],
                "paper_avg_objective": paper[3],
                "paper_avg_trials": paper[4],
            }
        )
    return rows


def _cell(row: dict, columns: tuple[str, ...]) -> str:
    values = [str(row[c]) for c in columns]
    shown = [v for v in values if v not in ("", "/")]
    if not shown:
        return "/" if any(v == "/" for v in values) else ""
    return " ".join(values) if columns[-1].endswith("ci95") else " / ".join(values)


def markdown_table(rows: list[dict], full: bool = False) -> str:
    """The summary rows as a markdown table: the compact one (:data:`COMPACT_FIELDS`), or with
    ``full`` every column of summary.csv."""
    if full:
        heads = [h for _, h in SUMMARY_FIELDS]
        cells = [[str(r[c]) for c in SUMMARY_COLUMNS] for r in rows]
    else:
        heads = [gap_header(rows) if h == "avg gap" else h for h, _ in COMPACT_FIELDS]
        cells = [[_cell(r, cols) for _, cols in COMPACT_FIELDS] for r in rows]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    lines += ["| " + " | ".join(c) + " |" for c in cells]
    return "\n".join(lines)


def summary_notes(rows: list[dict], n_books: int = 3) -> str:
    """The paragraph under summary.md's header: units, what is averaged, the CIs, the gap's reference."""
    what = rows[0]["gap_reference"] if rows else IN_RUN
    if what.startswith(SHIPPED):
        ref = shipped_reference(n_books)
        gap = (
            f"the gap is to the shipped best known of each instance ({ref.label if ref else 'shipped'}; "
            "bookplace.evaluation.reference), "
            "the same whatever methods share the run (a negative gap: better than it)"
        )
    else:
        gap = (
            "the gap is to the best verified objective in this run (these are not the standard test "
            "instances the package ships a best known for), so it depends on the methods run together"
        )
    return (
        "Times in ms (online wall clock); time, objective (px², constant dropped), gap and trials are "
        "averaged over verified successes; success is judged by `verify`; the 95 % CIs are Wilson "
        f"score intervals over the n test instances; {gap}. The paper's columns are its solver's claim "
        "(Table I, N = 3). Every column (medians, p99, both claims with their CIs, cost) is in "
        "summary.csv.\n\n"
    )


def write_summary(rows: list[dict], out: Path, header: str = "", n_books: int = 3) -> str:
    """``summary.csv`` (every column) and ``summary.md`` (``header`` above the compact table) in
    ``out``; returns the compact table."""
    out = Path(out)
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, SUMMARY_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    table = markdown_table(rows)
    (out / "summary.md").write_text(header + summary_notes(rows, n_books) + table + "\n")
    return table
