"""The figures of an evaluation run (PNG and PDF each): success against data size with the paper's
points, solve-time distributions, and pictures of solved and failed shelves.

Each method has its own colour, marker and line style, and its points are shifted a little along
the data axis, so no line hides another. Success rates carry Wilson 95 % intervals
(:func:`bookplace.evaluation.tables.wilson_interval`). Files: ``success_vs_data``, ``solve_times``,
``shelves_<method>`` (solved shelves) and ``failures_<method>`` (failed ones: the scene before, the
placement after, every violation the verifier named marked and listed; colours in
:data:`bookshelf_env.render.VIOLATION_COLOURS`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from bookplace.evaluation.tables import method_groups, paper_points, wilson_interval
from bookplace.policies.registry import available_policies, policy_spec

FIGURE_FORMATS = ("png", "pdf")

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h", "p", "*", "d", "8")
_LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1)))


def _style(index: int) -> dict[str, Any]:
    """Colour, marker and line style of the index-th method: no two of the first 60 share all three."""
    return {
        "color": f"C{index % 10}",
        "marker": _MARKERS[index % len(_MARKERS)],
        "linestyle": _LINESTYLES[index % len(_LINESTYLES)],
    }


def _save(fig: Any, out: Path, stem: str, dpi: int = 120) -> list[Path]:
    paths = []
    for ext in FIGURE_FORMATS:
        path = Path(out) / f"{stem}.{ext}"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


def _rate(recs: list[dict]) -> tuple[float, float, float]:
    """(rate, low, high): verified success and its Wilson 95 % interval, low <= rate <= high."""
    k, n = sum(bool(r["verified_success"]) for r in recs), len(recs)
    lo, hi = wilson_interval(k, n)
    return k / n, min(lo, k / n), max(hi, k / n)  # exact bounds at 0 and n (no rounding below 0)


def plot_success(records: list[dict], out: Path, n_books: int = 3) -> list[Path]:
    """``success_vs_data``: verified success with Wilson 95 % intervals against data size (methods
    that learn) and per method (those that do not), the paper's claimed figures as stars."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    groups = method_groups(records)
    methods = list(dict.fromkeys(m for m, _, _ in groups))
    styles = {m: _style(i) for i, m in enumerate(methods)}
    learned = [m for m in methods if _needs_data(m)]
    fixed = [m for m in methods if not _needs_data(m)]
    paper = [p for p in paper_points(methods, n_books) if p.success is not None]
    panels = [p for p in (learned, fixed) if p]
    widths = [5.0 if p is learned else max(2.5, 0.6 * len(p)) for p in panels]
    fig, axes = plt.subplots(
        1, len(panels), figsize=(max(7.5, sum(widths) + 1.5), 4.8), squeeze=False,
        gridspec_kw={"width_ratios": widths},
    )  # fmt: skip
    axes = list(axes[0])
    handles: list[Any] = []
    if learned:
        ax = axes.pop(0)
        sizes_all = sorted({s for m, s, _ in groups if m in learned})
        for j, m in enumerate(learned):
            pts = [(s, *_rate(recs)) for mm, s, recs in groups if mm == m]
            shift = 1.035 ** (j - (len(learned) - 1) / 2)  # a small dodge on the log axis
            xs = np.array([p[0] for p in pts], dtype=float) * shift
            rate, lo, hi = (np.array([p[i] for p in pts]) for i in (1, 2, 3))
            st = styles[m]
            ax.fill_between(xs, lo, hi, color=st["color"], alpha=0.12, linewidth=0)
            h = ax.errorbar(
                xs, rate, yerr=[rate - lo, hi - rate], capsize=3, markersize=6, linewidth=1.6,
                markerfacecolor="white" if j % 2 else st["color"], label=m, **st,
            )  # fmt: skip
            handles.append(h)
            for p in paper:
                if p.method == m:
                    ax.plot(
                        p.data_size, p.success, marker="v" if p.upper_bound else "*", markersize=13,
                        color=st["color"], markeredgecolor="black", markeredgewidth=0.7, linestyle="none",
                    )  # fmt: skip
        ax.set_xscale("log")
        ticks = sorted(set(sizes_all) | {p.data_size for p in paper if p.method in learned})
        ax.set_xticks(ticks, [str(t) for t in ticks])
        ax.minorticks_off()
        ax.set(xlabel="training instances (solved)", ylabel="verified success rate", ylim=(-0.03, 1.03))
        ax.set_title("methods that learn", fontsize=10)
        ax.grid(alpha=0.3)
    if fixed:
        ax = axes.pop(0)
        for i, m in enumerate(fixed):
            recs = [r for mm, _, rr in groups if mm == m for r in rr]
            rate, lo, hi = _rate(recs)
            st = styles[m]
            h = ax.errorbar(
                [i], [rate], yerr=[[rate - lo], [hi - rate]], capsize=4, markersize=7,
                label=f"{m} (no data)", **{**st, "linestyle": "none"},
            )  # fmt: skip
            handles.append(h)
            for p in paper:
                if p.method == m:
                    ax.plot(
                        i + 0.25, p.success, marker="v" if p.upper_bound else "*", markersize=13,
                        color=st["color"], markeredgecolor="black", markeredgewidth=0.7, linestyle="none",
                    )  # fmt: skip
        ax.set_xticks(range(len(fixed)), fixed, rotation=35, ha="right", fontsize=8)
        ax.set_xlim(-0.6, len(fixed) - 0.4)
        ax.set(ylim=(-0.03, 1.03))
        ax.set_title("methods without training data", fontsize=10)
        ax.grid(alpha=0.3, axis="y")
        if not learned:
            ax.set_ylabel("verified success rate")
    n_values = sorted({len(recs) for _, _, recs in groups})
    if paper:
        handles.append(
            Line2D([], [], marker="*", color="grey", markeredgecolor="black", markersize=12,
                   linestyle="none", label="paper, Table I (its solver's claim)")
        )  # fmt: skip
    if any(p.upper_bound for p in paper):
        handles.append(
            Line2D([], [], marker="v", color="grey", markeredgecolor="black", markersize=10,
                   linestyle="none", label="paper: below this value")
        )  # fmt: skip
    fig.suptitle(
        f"Verified success, N = {n_books} (bars and bands: Wilson 95 % CI, n = "
        f"{'/'.join(map(str, n_values))} test instances)",
        fontsize=10,
    )
    fig.legend(handles=handles, loc="lower center", ncol=min(4, len(handles)), fontsize=7.5, frameon=False)
    rows = math.ceil(len(handles) / 4)
    fig.tight_layout(rect=(0, 0.04 * rows + 0.01, 1, 1))
    paths = _save(fig, out, "success_vs_data")
    plt.close(fig)
    return paths


def plot_times(records: list[dict], out: Path, n_books: int = 3) -> list[Path]:
    """``solve_times``: solve-time distributions [ms] per (method, size), all attempts; the paper's
    average times as stars where it gives them."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    groups = method_groups(records)
    methods = list(dict.fromkeys(m for m, _, _ in groups))
    styles = {m: _style(i) for i, m in enumerate(methods)}
    paper = {(p.method, p.data_size): p.avg_time_ms for p in paper_points(methods, n_books)}
    fig, ax = plt.subplots(figsize=(max(6.0, 0.42 * len(groups) + 1.5), 4.8))
    data = [[max(r["solve_time_s"] * 1e3, 1e-3) for r in recs] for _, _, recs in groups]
    labels = [f"{m} ({s})" if _needs_data(m) else m for m, s, _ in groups]
    box = ax.boxplot(data, tick_labels=labels, patch_artist=True, widths=0.6, showfliers=True)
    for patch, median, (m, _, _) in zip(box["boxes"], box["medians"], groups, strict=True):
        patch.set(facecolor=styles[m]["color"], alpha=0.35)
        median.set(color="black")
    starred = False
    for i, (m, s, _) in enumerate(groups, 1):
        value = paper.get((m, s))
        if value is not None:
            ax.plot(i, value, marker="*", markersize=12, color=styles[m]["color"], markeredgecolor="black",
                    linestyle="none")  # fmt: skip
            starred = True
    ax.set(ylabel="solve time [ms] (log scale)", yscale="log")
    ax.set_title(f"Solve-time distributions, N = {n_books} (every attempt; wall clock)", fontsize=10)
    ax.tick_params(axis="x", labelsize=7, labelrotation=40)
    for label in ax.get_xticklabels():
        label.set_horizontalalignment("right")
    ax.set_xlabel("method (training instances)", fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    if starred:
        ax.legend(
            handles=[Line2D([], [], marker="*", color="grey", markeredgecolor="black", markersize=11,
                            linestyle="none", label="paper's average time (KNITRO / Gurobi, i7)")],
            fontsize=8, loc="upper left",
        )  # fmt: skip
    fig.tight_layout()
    paths = _save(fig, out, "solve_times")
    plt.close(fig)
    return paths


def _needs_data(method: str) -> bool:
    return method in available_policies() and policy_spec(method).needs_data


def plot_shelves(records: list[dict], out: Path, pictures: int = 3) -> list[Path]:
    """Per method, ``shelves_<m>`` (up to ``pictures`` verified placements) and ``failures_<m>``
    (up to ``pictures`` failed ones, before and after, with their violations)."""
    import matplotlib.pyplot as plt

    from bookshelf_env import Instance, verify
    from bookshelf_env.render import render_scene

    paths: list[Path] = []
    if pictures < 1:
        return paths
    for method in dict.fromkeys(m for m, _, _ in method_groups(records)):
        mine = [r for r in records if r["method"] == method]
        solved = [r for r in mine if r["verified_success"]][:pictures]
        if solved:
            fig, axes = plt.subplots(1, len(solved), figsize=(3.2 * len(solved), 2.6), squeeze=False)
            for ax, r in zip(axes[0], solved, strict=True):
                inst = Instance.from_dict(r["instance"])
                placement = np.array(r["placement"])
                ax.imshow(render_scene(inst, placement, verify(inst, placement)))
                ax.set_title(f"seed {r['seed']}: cost {r['cost']:.0f} px²", fontsize=8)
                ax.axis("off")
            fig.suptitle(f"{method}: solved shelves (stored blue, inserted orange)", fontsize=9)
            fig.tight_layout()
            paths += _save(fig, out, f"shelves_{method}", dpi=110)
            plt.close(fig)
        # placements the verifier rejected first (their violations are drawn), then empty answers
        failed = sorted(
            (r for r in mine if not r["verified_success"]), key=lambda r: r.get("placement") is None
        )[:pictures]
        if failed:
            paths += _plot_failures(method, failed, out)
    return paths


def _plot_failures(method: str, failed: list[dict], out: Path) -> list[Path]:
    import textwrap

    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from bookshelf_env import Instance, verify
    from bookshelf_env.render import VIOLATION_COLOURS, render_scene

    fig, axes = plt.subplots(len(failed), 2, figsize=(7.0, 2.9 * len(failed)), squeeze=False)
    kinds: set[str] = set()
    for (before, after), r in zip(axes, failed, strict=True):
        inst = Instance.from_dict(r["instance"])
        before.imshow(render_scene(inst))
        before.set_title(f"seed {r['seed']}, size {r['data_size']}: before (book in hand above)", fontsize=8)
        if r.get("placement") is None:
            after.text(0.5, 0.5, f"no placement returned\n(status: {r.get('solver_status', '?')})",
                       ha="center", va="center", fontsize=9, transform=after.transAxes)  # fmt: skip
            caption = "the solver returned nothing"
        else:
            placement = np.array(r["placement"])
            # physics="always" so a geometric failure also shows where physics would move the books
            verdict = verify(inst, placement, physics="always")
            after.imshow(render_scene(inst, placement, verdict))
            kinds |= {v.kind for v in verdict.violations}
            judged = r.get("violations") or [str(v) for v in verdict.violations]
            caption = "; ".join(judged) or "no violation named"
        claimed = "solver claimed success" if r.get("solver_success") else "solver claimed failure"
        after.set_title(f"after: rejected by verify ({claimed})", fontsize=8)
        after.set_xlabel("\n".join(textwrap.wrap(caption, 60)), fontsize=7)
        for ax in (before, after):
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(
        f"{method}: failed placements and the verifier's violations (listed under each; outlines: "
        "the books concerned;\nthin rings: where the stability test moved them, run here even where "
        "the geometry already failed)",
        fontsize=8,
    )
    handles = [
        Patch(facecolor="white", edgecolor=np.array(VIOLATION_COLOURS[k]) / 255, linewidth=2, label=k)
        for k in VIOLATION_COLOURS
        if k in kinds
    ]
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=min(4, len(handles)), fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.05 if handles else 0, 1, 0.97))
    paths = _save(fig, out, f"failures_{method}", dpi=110)
    plt.close(fig)
    return paths


def write_plots(records: list[dict], out: Path, n_books: int = 3, pictures: int = 3) -> list[Path]:
    """Every figure of a run (PNG and PDF each) into ``out``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    if not records:
        return []
    return [
        *plot_success(records, out, n_books),
        *plot_times(records, out, n_books),
        *plot_shelves(records, out, pictures),
    ]
