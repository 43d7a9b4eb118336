"""Rewrite BENCHMARKS.md's current-numbers section from the stored result files.

The text between ``<!-- current:start -->`` and ``<!-- current:end -->`` is generated: a table of
headline figures (:data:`FIGURES`) and a table of methods (:data:`METHODS`), each entry taken from
the latest run (by its date) among the result files that holds it, and the list of those runs
with their provenance: measured by the harness (machine, load, commit and command from its
header), or transcribed from the history below with the date, machine, load and command given
there. Everything outside the markers is left alone.

    python benchmarks/run.py report            # rewrite BENCHMARKS.md from benchmarks/results/
    python benchmarks/run.py report --check    # exit 1 if it would change
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness import Run, describe, read_results

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
MARKDOWN = ROOT / "BENCHMARKS.md"
START, END = "<!-- current:start -->", "<!-- current:end -->"


@dataclass(frozen=True)
class Figure:
    """One line of the figures table: ``metrics`` of a suite's rows whose params include ``where``,
    formatted with ``fmt`` (values positionally, the rows' params by name). A metric may be a pair
    (name, more params it must match)."""

    group: str
    what: str
    suites: tuple[str, ...]
    metrics: tuple[str | tuple[str, Mapping[str, Any]], ...]
    fmt: str
    where: Mapping[str, Any] = field(default_factory=dict)
    run_where: Mapping[str, Any] = field(default_factory=dict)  # the run's own params must include these


@dataclass(frozen=True)
class Method:
    """One line of the methods table: a policy at a data size, on mpcc or best labels."""

    method: str
    data: int
    label: str = "mpcc"


W, S, L = "The world (BookPlace-v0, N = 3)", "Solver pieces", "Learners and labels"
E = "The sweep (evaluate.py)"
P = "Policy queries: this code over the code before issue 29 (bc168af), interleaved (query_ab)"
D = "Outside the training distribution (shift; trained on 1000 rows of the paper's, labels best)"
D_MPCC = "The same, trained on 1000 rows of the paper's MPCC labels"
SHIFTS = ("paper", "wide", "tall", "narrow", "tilted")
R = "Policy queries in one interleaved run (route; 1000 MPCC rows, 400 queries)"
_OLD_COCO = "coco_miqp_exact[head_bits=3,n_solutions=5]"


def _shift(name: str, label: str) -> Figure:
    what = "the paper's test set" if name == "paper" else f"{name}@v1"
    knn, ranked = {"method": "knn_exact"}, {"method": "knn_exact_diverse_ranked"}
    return Figure(
        D if label == "best" else D_MPCC,
        f"{what}: knn_exact verified, safety net, gap; knn_exact_diverse_ranked's verified, safety net, gap",
        ("shift",),
        (("verified", knn), ("safety_net", knn), ("gap", knn), ("verified", ranked), ("safety_net", ranked),
         ("gap", ranked)),
        "{0:.2f} %, {1:.2f} %, {2:.2f} %; {3:.2f} %, {4:.2f} %, {5:.2f} %", {"distribution": f"{name}@v1"},
        run_where={"label": label},
    )  # fmt: skip


FIGURES = (
    Figure(W, "verify, default (geometry first, early stop): median / p90 per call", ("verify",),
           ("median", "p90"), "{0:.2f} / {1:.2f} ms CPU", {"way": "new"}),
    Figure(W, "verify, full 1 s settle, physics always: median / p90", ("verify",),
           ("median", "p90"), "{0:.2f} / {1:.2f} ms CPU", {"way": "full"}),
    Figure(W, "default over full settle, at the median", ("verify",), ("speedup_median",), "{0:.2f}×",
           {"over": "full"}),
    Figure(W, "fast verify's verdict equals the full settle's", ("verify",), ("agree",),
           "{k} / {of} placements", {"ways": "new vs full"}),
    Figure(W, "verify now over before issue 29 (bc168af), median / p90; verdicts differing at all",
           ("verify",), ("ratio_median", "ratio_p90", "verdicts_differ"), "{0:.2f}× / {1:.2f}×, {2} differ",
           {"n_books": 3}),
    Figure(W, "generator throughput, one process", ("generator",), ("throughput", "accepted"),
           "{0:.1f} instances/s ({1:.1f} % of draws accepted)", run_where={"n_books": 3}),
    Figure(W, "before-scene / constructive placement pass verify", ("generator",),
           ("before_passes", "constructive_passes"), "{0:.2f} % / {1:.2f} %", run_where={"n_books": 3}),
    Figure(W, "env episode (reset + step), constructive action", ("env",), ("episodes_per_s",),
           "{0:.1f} episodes/s", {"action": "constructive"}),
    Figure(W, "env reset / step median, constructive action", ("env",),
           (("median", {"what": "reset"}), ("median", {"what": "step"})), "{0:.1f} / {1:.2f} ms",
           {"action": "constructive"}),
    Figure(W, "env with the pool, residual action, random: single reset + step; async n = 2, over single",
           ("env_throughput",), (("episodes_per_s", {"env": "single"}),
                                 ("episodes_per_s", {"env": "BookPlaceVec-v0 async", "n": 2})),
           "{0:.0f}/s; {1:.0f}/s, {x_single}×", {"action": "residual", "pool": "1500 seeds"}),
    Figure(W, "env without a pool, absolute action, random: the same", ("env_throughput",),
           (("episodes_per_s", {"env": "single"}),
            ("episodes_per_s", {"env": "BookPlaceVec-v0 async", "n": 2})),
           "{0:.0f}/s; {1:.0f}/s, {x_single}×", {"action": "absolute", "pool": "none"}),
    Figure(S, "pinned QP (PIQP, envelope): median trial, feasible / infeasible", ("pinned_qp",),
           ("median_feasible", "median_infeasible"), "{0:.2f} / {1:.2f} ms",
           {"backend": "piqp", "form": "envelope"}),
    Figure(S, "exact re-solve from the MPCC's own solutions: median / p90, verified", ("exact",),
           ("median", "p90", "verified"), "{0:.2f} / {1:.2f} ms, {k} of {of} verified",
           {"source": "own_mpcc", "normals": "mix", "lean": "contact", "kkt": "sparse_ldlt_cond"}),
    Figure(S, "ADMM, the paper's row (binary_scale 1, no exact-row check), 150 training seeds: claimed / "
           "verified", ("admm_sweep",), ("claimed", "verified"), "{0:.1f} % / {1:.1f} %",
           {"setting": "binary_scale=1, exact_tol=None"}),
    Figure(S, "ADMM, the strict claim (admm_strict), 150 training seeds: claimed / verified", ("admm_sweep",),
           ("claimed", "verified"), "{0:.1f} % / {1:.1f} %",
           {"setting": "strict (binary_scale=M, exact_tol=1e-3)"}),
    Figure(L, "KNN query, brute force, continuous x (k = 3): median / p99", ("learner_speed",),
           ("median", "p99"), "{0:.3f} / {1:.3f} ms ({rows} rows)",
           {"learner": "knn", "target": "x", "search": "brute"}),
    Figure(L, "KNN query, brute force, binaries (k = 10): median / p99", ("learner_speed",),
           ("median", "p99"), "{0:.3f} / {1:.3f} ms ({rows} rows)",
           {"learner": "knn", "target": "binaries", "search": "brute"}),
    Figure(L, "CoCo inference, coco_miqp_exact's network (1000 units, mode bits), 30 000 rows",
           ("learner_speed",), ("median", "p99"), "{0:.3f} / {1:.3f} ms", {"learner": "coco", "hidden": 1000,
                                                                            "rows": 30000}),
    Figure(L, "CoCo inference, the paper's network (10 000 units), 30 000 rows", ("learner_speed",),
           ("median",), "{0:.1f} ms", {"learner": "coco", "hidden": 10000, "rows": 30000}),
    Figure(L, "CoCo training, coco_miqp_exact's network, 30 000 rows", ("coco_scale", "train"),
           ("train", "epochs"), "{0:.0f} s ({1:.0f} epochs)",
           {"learner": "coco_exact_learner", "rows": 30000}),
    Figure(L, "CoCo training, the paper's network, 30 000 rows", ("train",), ("train", "epochs"),
           "{0:.0f} s ({1:.0f} epochs)", {"learner": "coco", "rows": 30000}),
    Figure(L, "CoCo training step, paper's network (10 000 × 4832), fused Adam", ("coco_step",),
           ("step_median", "update_median"), "{0:.0f} ms (update {1:.0f} ms), torch threads: {threads}",
           {"kernel": "fused", "hidden": 10000, "classes": 4832}),
    Figure(L, "labels, one process, N = 3: mpcc", ("labels",), ("rows_per_s_per_core",),
           "{0:.2f} rows/s/core ({seeds} seeds)", {"label": "mpcc", "n_books": 3}),
    Figure(L, "labels, one process, N = 3: best of three starts", ("labels",), ("rows_per_s_per_core",),
           "{0:.2f} rows/s/core ({seeds} seeds)", {"label": "best", "n_books": 3}),
    Figure(E, "evaluate.py --backend ray, knn_mpcc: records/s at 1 / 2 CPUs (a private Ray)", ("ray_sweep",),
           (("records_per_s", {"cpus": 1}), ("records_per_s", {"cpus": 2})), "{0:.2f} / {1:.2f} records/s",
           {"backend": "ray", "where": "local"}),
    Figure(E, "the same: share of the CPUs' time outside the solves, 1 / 2 CPUs", ("ray_sweep",),
           (("outside_solves", {"cpus": 1}), ("outside_solves", {"cpus": 2})), "{0:.0%} / {1:.0%}",
           {"backend": "ray", "where": "local"}),
    Figure(E, "Ray's records equal to the process backend's, every non-timing field (1 worker)",
           ("ray_sweep",), ("equal_to_process_1", "records"), "{0:.0f} of {1:.0f} ({methods})",
           {"backend": "ray", "cpus": 1}),
    Figure(E, "two ray-start nodes, one killed mid-sweep, then a resume: records, duplicated, missing",
           ("ray_sweep",), ("records_after_resume", "duplicates", "missing"), "{0:.0f}, {1:.0f}, {2:.0f}"),
    Figure(P, "knn_exact, 1000 MPCC rows, 400 queries: median / p99 ratio; verdicts differing; largest "
           "placement difference", ("query_ab",),
           ("ratio_median", "ratio_p99", "verdicts_differ", "placement_max_diff"),
           "{0:.2f}× / {1:.2f}×, {2} differ, {3:.2g} px", {"method": "knn_exact", "data": 1000}),
    Figure(P, "coco_miqp_exact, 1000 MPCC rows, 400 queries: the same", ("query_ab",),
           ("ratio_median", "ratio_p99", "verdicts_differ", "placement_max_diff"),
           "{0:.2f}× / {1:.2f}×, {2} differ, {3:.2g} px", {"method": "coco_miqp_exact", "data": 1000}),
    Figure(P, "knn_exact's median against N (labels from several starts): power law, R²", ("n_sweep",),
           ("growth_power", "growth_power_r2"), "∝ N^{0:.2f}, R² {1:.2f} (N = {ns})",
           {"method": "knn_exact"}),
    Figure(R, "coco_miqp_exact (6 stored solutions first) / knn_exact, median ms: each, ratio",
           ("route",), (("median", {"method": "coco_miqp_exact"}), ("median", {"method": "knn_exact"}),
                        ("speedup_median", {"method": "coco_miqp_exact", "over": "knn_exact:1000"})),
           "{0:.2f} / {1:.2f} ms, {2:.2f}× knn_exact's speed", {"data": 1000},
           run_where={"methods": ["knn_exact:1000", "coco_miqp_exact:1000",
                                  "coco_miqp_exact:1000:head_bits=3,n_solutions=5"]}),
    Figure(R, "the same run: coco_miqp_exact now and its old setting (3 bits, 5 solutions): verified, "
           "median ms, mean objective", ("route",),
           (("verified", {"method": "coco_miqp_exact"}), ("median", {"method": "coco_miqp_exact"}),
            ("objective_mean", {"method": "coco_miqp_exact"}), ("verified", {"method": _OLD_COCO}),
            ("median", {"method": _OLD_COCO}), ("objective_mean", {"method": _OLD_COCO})),
           "{0:.2f} %, {1:.2f} ms, {2:.0f} px²; old {3:.2f} %, {4:.2f} ms, {5:.0f} px²", {"data": 1000}),
    *(_shift(name, label) for label in ("best", "mpcc") for name in SHIFTS),
)  # fmt: skip
METHODS = (
    Method("constructive", 0),
    Method("mpcc_manual", 0),
    Method("mpcc_constructive", 0),
    Method("admm", 0),
    Method("admm_strict", 0),
    Method("admm_finish", 0),
    Method("knn_mpcc", 100),
    Method("knn_mpcc", 500),
    Method("knn_mpcc", 1000),
    Method("knn_mpcc_verified", 1000),
    Method("knn_miqp", 1000),
    Method("knn_miqp_verified", 1000),
    Method("coco_miqp", 1000),
    Method("coco_miqp_verified", 1000),
    Method("knn_miqp_polish", 1000),
    Method("knn_exact", 1000),
    Method("knn_miqp_exact", 1000),
    Method("coco_miqp_exact", 1000),
    Method("knn_mpcc", 1000, "best"),
    Method("knn_exact", 1000, "best"),
    Method("knn_exact_cheapest", 1000, "best"),
    Method("coco_miqp_exact", 1000, "best"),
    Method("coco_miqp", 30000, "best"),
    Method("best_of_starts", 0, "best"),
)
TIMED = {"route": "every query", "evaluate": "verified queries"}


def _matches(params: Mapping[str, Any], where: Mapping[str, Any]) -> bool:
    return all(k in params and params[k] == v for k, v in where.items())


def _find(run: Run, metric: str, where: Mapping[str, Any]) -> dict | None:
    for row in run.rows:
        if row["metric"] == metric and row["value"] is not None and _matches(row["params"], where):
            return row
    return None


def _hits(
    runs: list[Run], suites: tuple[str, ...], metrics: tuple, where, run_where
) -> list[tuple[Run, list[dict]]]:
    """Every run of ``suites`` holding all ``metrics`` (with ``where``), and those rows; oldest first."""
    out = []
    for run in runs:
        if run.header["suite"] not in suites or not _matches(run.header.get("params", {}), run_where):
            continue
        found = [
            _find(run, m, where) if isinstance(m, str) else _find(run, m[0], {**where, **m[1]})
            for m in metrics
        ]
        if all(found):
            out.append((run, found))
    return sorted(out, key=lambda hit: hit[0].header["started"])


def slug(title: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", title.strip().lower())
    return text.replace(" ", "-")


def _provenance(run: Run, root: Path) -> str:
    h = run.header
    try:
        where = run.path.resolve().relative_to(root)
    except ValueError:
        where = run.path
    if h["provenance"] == "transcribed":
        section = h.get("source_section", "")
        link = f"[“{section}”](#{slug(section)})" if section else "the history"
        m, ld = h["machine"], h["load"]
        commit = (h.get("git") or {}).get("commit")
        note = f" ({h['note']})" if h.get("note") else ""
        return (
            f"transcribed from {link}: {h['started']}, {m.get('description', '?')}, load "
            f"{ld.get('note', '?')}{f', commit {commit}' if commit else ''}; `{h['command']}`{note}"
        )
    return f"measured: {describe(h)}; `{h['command']}` ({where})"


def render(runs: list[Run], root: Path = ROOT) -> str:
    """The generated section (without the markers)."""
    used: list[Run] = []

    def key(run: Run) -> str:
        if run not in used:
            used.append(run)
        return f"[{used.index(run) + 1}]"

    def figure(f: Figure, hit: tuple[Run, list[dict]]) -> str:
        run, rows = hit
        params = {k: v for r in rows for k, v in r["params"].items()}
        return f"{f.fmt.format(*(r['value'] for r in rows), **params)} {key(run)}"

    lines = ["| | figure | value, source | the run before |", "|---|---|---|---|"]
    group = None
    for f in FIGURES:
        hits = _hits(runs, f.suites, f.metrics, f.where, f.run_where)
        now = figure(f, hits[-1]) if hits else "not measured yet"
        before = figure(f, hits[-2]) if len(hits) > 1 else ""
        lines.append(f"| {f.group if f.group != group else ''} | {f.what} | {now} | {before} |")
        group = f.group
    lines += [
        "",
        "Methods, N = 3, the 400 test instances (seeds 1 000 000 …), `BookPlace-v0`'s verifier; data =",
        "solved training rows; labels: `mpcc` the manual-guess MPCC's (the paper's), `best` the cheapest",
        "verified of three starts; times per query over every query (the `route` suite, the methods",
        "interleaved) or over the verified ones (an `evaluate.py` summary). Before 2026-12-20 (issue 26)",
        "`knn_mpcc`, `knn_miqp` and `coco_miqp` stopped at the first candidate `verify` accepted; they",
        "now stop at the first the solver claims, as the paper's algorithms do, so their runs before",
        "are of the loop now named `*_verified`, and `admm`'s of the claim now named `admm_strict`:",
        "",
        "| method | data | labels | verified | median / p99 ms | timed over, source | the run before |",
        "|---|---|---|---|---|---|---|",
    ]

    def method(hit: tuple[Run, list[dict]]) -> tuple[str, str]:
        run, (ver, med, p99) = hit
        timed = TIMED[run.header["suite"]]
        return f"{ver['value']:.2f} % | {med['value']:.1f} / {p99['value']:.1f} | {timed} {key(run)}", (
            f"{ver['value']:.2f} %, {med['value']:.1f} / {p99['value']:.1f} ms, {timed} {key(run)}"
        )

    metrics = ("verified", "median", "p99")
    for m in METHODS:
        hits = _hits(runs, ("evaluate",), metrics, {"method": m.method, "data": m.data, "label": m.label}, {})
        if m.label == "mpcc":  # the route suite fits its learners on mpcc labels
            hits += _hits(runs, ("route",), metrics, {"method": m.method, "data": m.data}, {})
        hits.sort(key=lambda hit: hit[0].header["started"])
        label = m.label if m.data else "–"
        if not hits:
            lines.append(f"| {m.method} | {m.data} | {label} | not measured yet | | | |")
            continue
        now = method(hits[-1])[0]
        before = method(hits[-2])[1] if len(hits) > 1 else ""
        lines.append(f"| {m.method} | {m.data} | {label} | {now} | {before} |")
    lines += ["", "Sources:", ""]
    lines += [f"{i}. {_provenance(run, root)}" for i, run in enumerate(used, start=1)]
    return "\n".join(lines)


def load_runs(paths: list[Path]) -> list[Run]:
    """Every run of the result files (``*.jsonl`` in folders)."""
    runs: list[Run] = []
    for path in paths:
        files = sorted(path.glob("*.jsonl")) if path.is_dir() else [path]
        for file in files:
            runs += read_results(file)
    return runs


def rewrite(text: str, section: str) -> str:
    """``text`` with the part between the markers replaced by ``section``.

    Raises:
        ValueError: the markers are missing or out of order.
    """
    start, end = text.find(START), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the markdown needs {START} and then {END}")
    return text[: start + len(START)] + "\n" + section + "\n" + text[end:]


def main(results: list[Path], markdown: Path, check: bool = False) -> int:
    """Rewrite (or with ``check`` only compare) the generated section of ``markdown``."""
    text = markdown.read_text()
    new = rewrite(text, render(load_runs(results), root=markdown.resolve().parent))
    if check:
        if new != text:
            print(
                f"{markdown} is out of date with {', '.join(map(str, results))}: run benchmarks/run.py report"
            )
            return 1
        print(f"{markdown} is up to date")
        return 0
    if new != text:
        markdown.write_text(new)
        print(f"rewrote the current numbers of {markdown}")
    else:
        print(f"{markdown} already up to date")
    return 0
