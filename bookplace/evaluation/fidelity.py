"""The fidelity table: every Table I row of the paper beside ours, by the paper's rule and verified.

For each of the paper's rows (:data:`bookplace.policies.paper.FIDELITY_ROWS`) and data size in a
run, one line for the faithful method (the paper's loop, its stop rule, its labels), then its
variants (the same loop with verify in it, or a stricter claim) and our departures (our best route
on the same inputs). Columns: the paper's success (its solver's claim) and averages; ours by the
paper's rule (some candidate's solver status was success) and verified (``bookshelf_env.verify``),
each with its Wilson 95 % interval; the stop rule and label source the records name; the median
time, average objective and trials (ADMM: iterations) over the instances the paper's rule counts
as solved, as the paper averages over its successes.

Written as ``fidelity.md`` by ``evaluate.py`` whenever a run holds a Table I row;
``evaluate.py --readme README.md`` also puts it between the README's results markers, each row at
its largest data size (the full table stays in ``fidelity.md``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bookplace.evaluation.tables import wilson_interval
from bookplace.policies.paper import FIDELITY_ROWS
from bookplace.policies.registry import available_policies, policy_spec

README_START, README_END = "<!-- results:start -->", "<!-- results:end -->"
HEADER = (
    "| Table I row | data | method | stop rule | labels | paper: success (claim) | ours: claimed, "
    "the paper's rule [95% CI] | ours: verified [95% CI] | median time [ms] (paper: avg) | "
    "avg objective (paper) | avg trials (paper) |"
)


def fidelity_methods() -> tuple[str, ...]:
    """Every method the table shows: the paper's rows, their variants and our departures, once each."""
    out: list[str] = []
    for row, extra in FIDELITY_ROWS.items():
        out += [row, *extra["variants"], *extra["departures"]]
    return tuple(dict.fromkeys(out))


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k / n:.2%} [{lo:.1%}, {hi:.1%}]"


def _line(row: str, size: int, method: str, kind: str, recs: list[dict], paper: tuple[str, ...]) -> str:
    n = len(recs)
    claimed = [r for r in recs if r.get("any_candidate_claimed", r["solver_success"])]
    verified = sum(bool(r["verified_success"]) for r in recs)
    objectives = [r["objective"] for r in claimed if r.get("objective") is not None]

    def stat(values: list[float], fn: Any, fmt: str, theirs: str) -> str:
        ours = format(fn(values), fmt) if values else "/"
        return f"{ours} ({theirs})" if kind == "paper" and paper else ours

    p_success, p_time, _, p_obj, p_trials = paper if paper else ("–",) * 5
    cells = [
        policy_spec(row).label if kind == "paper" else "",
        str(size or "–"),
        f"`{method}`" if kind == "paper" else f"↳ `{method}` ({kind})",
        "/".join(sorted({str(r.get("stop_on")) for r in recs})),
        "/".join(sorted({str(r.get("label") or "–") for r in recs})),
        p_success if kind == "paper" else "",
        _rate(len(claimed), n),
        _rate(verified, n),
        stat([r["solve_time_s"] * 1e3 for r in claimed], np.median, ".1f", p_time),
        stat(objectives, np.mean, ".0f", p_obj),
        stat([r["trials"] for r in claimed], np.mean, ".2f", p_trials),
    ]
    return "| " + " | ".join(cells) + " |"


def fidelity_table(records: list[dict], n_books: int = 3, largest_only: bool = False) -> str:
    """The table as markdown (empty when the records hold no Table I row); ``largest_only``: each
    row at its largest data size only (the README's compact form)."""
    by: dict[tuple[str, int], list[dict]] = {}
    for r in records:
        by.setdefault((r["method"], r["data_size"]), []).append(r)
    known = set(available_policies())
    lines = [HEADER, "|" + "---|" * HEADER.count(" | ") + "---|"]
    for row, extra in FIDELITY_ROWS.items():
        if row not in known:
            continue
        sizes = sorted({s for (m, s) in by if m == row})
        for size in sizes[-1:] if largest_only else sizes:
            paper = policy_spec(row).paper.get(size, ()) if n_books == 3 else ()
            lines.append(_line(row, size, row, "paper", by[(row, size)], paper))
            for kind, methods in (("variant", extra["variants"]), ("ours", extra["departures"])):
                for m in methods:
                    if (m, size) in by:
                        lines.append(_line(row, size, m, kind, by[(m, size)], ()))
    if len(lines) == 2:
        return ""
    n_values = sorted({len(v) for v in by.values()})
    note = (
        f"\nN = {n_books}, n = {'/'.join(map(str, n_values))} test instances. The paper's figures are its "
        "solver's claim (KNITRO / Gurobi, i7-7800X); \"claimed, the paper's rule\" is ours by that rule "
        "(some candidate's solver status was success), \"verified\" is `verify`'s verdict on the returned "
        "placement. Time, objective and trials are over the instances the paper's rule counts as solved. "
        "Objectives read more negative than the paper's because our generator's shelf is the math "
        "model's (thick walls at ±88 px, corners cut inwards), so books settle further apart "
        "(docs/formulation.md, BENCHMARKS.md). The paper's CoCo rows are at 15 000–80 000 rows.\n"
    )
    return "\n".join(lines) + "\n" + note


def write_fidelity(records: list[dict], out: Path, n_books: int = 3, readme: Path | None = None) -> str:
    """``fidelity.md`` in ``out`` (and, with ``readme``, the table between its results markers)."""
    table = fidelity_table(records, n_books)
    if not table:
        return ""
    (Path(out) / "fidelity.md").write_text("# Table I, the paper's rows beside ours\n\n" + table)
    if readme is not None:
        text = Path(readme).read_text()
        if README_START not in text or README_END not in text:
            raise ValueError(f"{readme} has no {README_START} … {README_END} markers for the table")
        head, rest = text.split(README_START, 1)
        _, tail = rest.split(README_END, 1)
        compact = fidelity_table(records, n_books, largest_only=True)
        Path(readme).write_text(f"{head}{README_START}\n{compact}{README_END}{tail}")
    return table
