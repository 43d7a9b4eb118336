"""Every method against the shift: ``shift.md``, ``shift.csv`` and ``shift.png`` of a run over several
test distributions (``evaluate.py --test-distribution paper wide ...``).

One row per (method, data size, distribution): verified success and the safety net's share (the
``fallback_used`` records: the answer came from the route's last resort, not its learner), each with
its Wilson 95 % interval, the median and p99 time over every query, and the mean gap of verified
answers to the best known of that distribution's instances, chosen as summary.md chooses it
(:func:`~bookplace.evaluation.tables.gap_reference`): on the paper's test set the shipped reference,
on a shifted one the best of the run's own records and ``--reference`` (a seed names another shelf
there, and the shipped reference, matched by Θ, does not cover it).
The methods are trained on the paper's distribution whatever they are tested on.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from bookplace.evaluation.records import reference_objectives
from bookplace.evaluation.tables import gap_reference, method_groups, objective_gap, wilson_interval

SHIFT_COLUMNS = (
    "method",
    "data_size",
    "distribution",
    "n",
    "verified_success",
    "verified_ci95",
    "fallback_used",
    "fallback_ci95",
    "median_time_ms",
    "p99_time_ms",
    "avg_gap",
    "gap_reference",
)


def _share(k: int, n: int) -> tuple[float, str]:
    lo, hi = wilson_interval(k, n)
    return k / n, f"[{lo:.1%}, {hi:.1%}]"


def shift_references(folders: tuple[Path, ...], runs: dict[str, list[dict]]) -> dict[str, dict[int, float]]:
    """Each distribution's seed -> best known objective from the ``--reference`` ``folders``' records
    on its instances (matched on Θ, so another distribution's never count); empty without folders."""
    return {name: reference_objectives(folders, records) for name, records in runs.items()} if folders else {}


def shift_rows(
    runs: dict[str, list[dict]], n_books: int, references: dict[str, dict[int, float]] | None = None
) -> list[dict]:
    """The rows of :data:`SHIFT_COLUMNS` for ``runs`` (distribution name -> its records), in the
    registry's method order, the distributions in the order given."""
    rows: list[dict] = []
    for name, records in runs.items():
        best, what = gap_reference(records, n_books, (references or {}).get(name))
        for method, size, recs in method_groups(records):
            n = len(recs)
            ok = [r for r in recs if r["verified_success"]]
            verified, verified_ci = _share(len(ok), n)
            fallback, fallback_ci = _share(sum(bool(r.get("fallback_used")) for r in recs), n)
            ms = [r["solve_time_s"] * 1e3 for r in recs]
            gaps = [objective_gap(r["objective"], best[(n_books, int(r["seed"]))]) for r in ok]
            rows.append(
                {
                    "method": method,
                    "data_size": size,
                    "distribution": name,
                    "n": n,
                    "verified_success": verified,
                    "verified_ci95": verified_ci,
                    "fallback_used": fallback,
                    "fallback_ci95": fallback_ci,
                    "median_time_ms": float(np.median(ms)),
                    "p99_time_ms": float(np.percentile(ms, 99)),
                    "avg_gap": float(np.mean(gaps)) if gaps else float("nan"),
                    "gap_reference": what,
                }
            )
    return rows


def shift_table(rows: list[dict]) -> str:
    """The rows as a markdown table: one line per (method, size), one column group per distribution."""
    names = list(dict.fromkeys(r["distribution"] for r in rows))
    cells = {(r["method"], r["data_size"], r["distribution"]): r for r in rows}
    head = "| method | data | " + " | ".join(names) + " |"
    lines = [head, "|" + "---|" * (2 + len(names))]
    for method, size in dict.fromkeys((r["method"], r["data_size"]) for r in rows):
        out = []
        for name in names:
            r = cells.get((method, size, name))
            if r is None:
                out.append("")
                continue
            gap = "/" if np.isnan(r["avg_gap"]) else f"{r['avg_gap']:.2%}"
            out.append(
                f"{r['verified_success']:.1%} {r['verified_ci95']}; net {r['fallback_used']:.1%}; "
                f"{r['median_time_ms']:.1f} ms; gap {gap}"
            )
        lines.append(f"| {method} | {size or ''} | " + " | ".join(out) + " |")
    return "\n".join(lines)


def write_shift(rows: list[dict], out: Path, header: str = "") -> str:
    """``shift.csv`` (every column), ``shift.md`` (``header`` above the table) and the figure
    ``shift.png`` / ``.pdf`` in ``out``; returns the table."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "shift.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, SHIFT_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    table = shift_table(rows)
    legend = (
        "Each cell: verified success [Wilson 95 %]; the safety net's share; median ms over every query; "
        "mean gap of verified answers to the distribution's best known (shift.csv's gap_reference "
        "says which). Trained on the paper's distribution.\n\n"
    )
    (out / "shift.md").write_text(header + legend + table + "\n")
    plot_shift(rows, out)
    return table


def plot_shift(rows: list[dict], out: Path) -> list[Path]:
    """Verified success, the safety net's share and the gap per method against the distribution."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bookplace.evaluation.figures import method_hatch, method_style

    names = list(dict.fromkeys(r["distribution"] for r in rows))
    series = list(dict.fromkeys((r["method"], r["data_size"]) for r in rows))
    cells = {(r["method"], r["data_size"], r["distribution"]): r for r in rows}
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    width = 0.8 / max(1, len(series))
    x = np.arange(len(names))
    for j, (method, size) in enumerate(series):
        label = f"{method} ({size})" if size else method
        color, hatch = method_style(method)["color"], method_hatch(method)
        got = [cells.get((method, size, d)) for d in names]
        at = x - 0.4 + width * (j + 0.5)
        for ax, key, scale in (
            (axes[0], "verified_success", 100),
            (axes[1], "fallback_used", 100),
            (axes[2], "avg_gap", 100),
        ):
            values = np.array([scale * r[key] if r is not None else np.nan for r in got], dtype=float)
            ax.bar(at, values, width, color=color, hatch=hatch, edgecolor="white",
                   linewidth=0, label=label if ax is axes[0] else None)  # fmt: skip
        for i, r in enumerate(got):  # the verified rate's interval
            if r is not None:
                lo, hi = wilson_interval(round(r["verified_success"] * r["n"]), r["n"])
                axes[0].plot([at[i], at[i]], [100 * lo, 100 * hi], color="black", lw=0.8)
    for ax, title in zip(
        axes,
        ("verified success (%) [Wilson 95 %]", "safety net's share (%)", "gap to best known (%)"),
        strict=True,
    ):
        ax.set_xticks(x, names)
        ax.set_title(title, fontsize=10)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].set_ylim(0, 105)
    for ax in axes[1:]:  # shares: zero is the floor, and an all-zero panel still shows a scale
        ax.set_ylim(0, max(1.0, ax.get_ylim()[1]))
    fig.suptitle("Against the shift: trained on the paper's distribution, tested on each")
    fig.tight_layout()
    # beside the panels, not under them: a long legend below would cover the distributions' names
    fig.legend(loc="center left", ncol=1 if len(series) <= 16 else 2, fontsize=8, bbox_to_anchor=(1.0, 0.5))
    paths = []
    for ext in ("png", "pdf"):
        path = out / f"shift.{ext}"
        fig.savefig(path, dpi=120, bbox_inches="tight")
        paths.append(path)
    plt.close(fig)
    return paths
