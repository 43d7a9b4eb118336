"""The figures of an evaluation run (PNG and PDF each): success against data size with the paper's
points, solve-time distributions, and pictures of solved and failed shelves.

Figures that cannot mislead:

- a method has one colour, marker and line style in every run (:func:`method_style`, fixed by its
  place in the registry, not by what else the run holds), and its points are shifted a little
  along the data axis, so no line hides another;
- the paper's Table I points are drawn above every line with a black edge, in their method's
  colour, and named in the legend per method; points at data sizes the run did not cover are left
  out and listed under the figure, so a panel spans only the data sizes run;
- rates are percent, as in the tables, with Wilson 95 % intervals
  (:func:`bookplace.evaluation.tables.wilson_interval`);
- time boxes are over verified successes, as the table's times; failed attempts are drawn apart as
  crosses, and the paper's mean times sit beside our mean (not our median);
- legends are outside the axes.

Files: ``success_vs_data``, ``solve_times``, ``shelves_<method>`` (solved shelves, before and after,
so a cost can be seen) and ``failures_<method>`` (failed ones: the scene before, the placement
after, every violation the verifier named marked and listed; colours in
:data:`bookshelf_env.render.VIOLATION_COLOURS`). Every book carries its index, the numbering the
violations use (``moved_by_physics[2]``).
"""

from __future__ import annotations

import zlib
from pathlib import Path
from typing import Any

import numpy as np

from bookplace.evaluation.tables import method_groups, paper_points, wilson_interval
from bookplace.policies.registry import available_policies, policy_spec

FIGURE_FORMATS = ("png", "pdf")

# 20 colours that stay apart on white: matplotlib's tab10 (its grey swapped for rust: grey is the
# figures' own ink), then ten darker or brighter ones (tab20's light shades are too close to their
# dark partners to tell apart in a legend)
PALETTE = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#b15928", "#bcbd22",
    "#17becf", "#000080", "#b8860b", "#006400", "#ff1493", "#00a0a0", "#8b0000", "#4b0082", "#808000",
    "#ff6347", "#2f4f4f",
)  # fmt: skip
# 12 markers (none the paper's star or triangle): with 20 colours no two of the first 60 methods share both
MARKERS = ("o", "s", "^", "D", "P", "X", "<", ">", "h", "p", "d", "8")
LINESTYLES = ("-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1)))
HATCHES = ("", "//", "..", "xx")  # bars: methods past the palette's length share a colour, not a hatch
_FAILED = "#444444"  # failed attempts in the time figure


def method_style(method: str) -> dict[str, Any]:
    """Colour, marker and line style of ``method``, the same in every run: fixed by its place in
    :func:`bookplace.available_policies` (a name outside the registry: by a hash of the name)."""
    index = _style_index(method)
    return {
        "color": PALETTE[index % len(PALETTE)],
        "marker": MARKERS[index % len(MARKERS)],
        "linestyle": LINESTYLES[index % len(LINESTYLES)],
    }


def method_hatch(method: str) -> str:
    """The bar hatch of ``method``: methods past the palette's length repeat a colour, not a hatch."""
    return HATCHES[(_style_index(method) // len(PALETTE)) % len(HATCHES)]


def _style_index(method: str) -> int:
    order = available_policies()
    return order.index(method) if method in order else len(order) + zlib.crc32(method.encode()) % 997


def _save(fig: Any, out: Path, stem: str, dpi: int = 120) -> list[Path]:
    paths = []
    for ext in FIGURE_FORMATS:
        path = Path(out) / f"{stem}.{ext}"
        fig.savefig(path, dpi=dpi, bbox_inches="tight")  # tight: the legends outside the axes are kept
        paths.append(path)
    return paths


def _rate(recs: list[dict]) -> tuple[float, float, float]:
    """(rate, low, high) in percent: verified success and its Wilson 95 % interval, low <= rate <= high."""
    k, n = sum(bool(r["verified_success"]) for r in recs), len(recs)
    lo, hi = wilson_interval(k, n)
    return 100 * k / n, 100 * min(lo, k / n), 100 * max(hi, k / n)  # exact bounds at 0 and n


def _needs_data(method: str) -> bool:
    return method in available_policies() and policy_spec(method).needs_data


def _paper_handle(method: str, upper_bound: bool) -> Any:
    from matplotlib.lines import Line2D

    what = "below this value" if upper_bound else "Table I, its solver's claim"
    return Line2D([], [], marker="v" if upper_bound else "*", markersize=11 if upper_bound else 13,
                  color=method_style(method)["color"], markeredgecolor="black", markeredgewidth=0.8,
                  linestyle="none", label=f"paper's {method} ({what})")  # fmt: skip


def _paper_mark(ax: Any, x: float, point: Any) -> None:
    """A paper point above every line (zorder), edged in black, in its method's colour."""
    ax.plot(
        x, 100 * point.success, marker="v" if point.upper_bound else "*",
        markersize=11 if point.upper_bound else 14, color=method_style(point.method)["color"],
        markeredgecolor="black", markeredgewidth=0.8, linestyle="none", zorder=10, clip_on=False,
    )  # fmt: skip


def success_layout(
    records: list[dict], n_books: int = 3
) -> tuple[list[str], list[str], list[int], list[Any], list[Any]]:
    """What ``success_vs_data`` draws: (methods that learn, methods without data, the data sizes
    run, the paper's points drawn, the paper's points left out because their data size was not run)."""
    groups = method_groups(records)
    methods = list(dict.fromkeys(m for m, _, _ in groups))
    learned = [m for m in methods if _needs_data(m)]
    fixed = [m for m in methods if not _needs_data(m)]
    sizes_run = sorted({s for m, s, _ in groups if m in learned})
    every = [p for p in paper_points(methods, n_books) if p.success is not None]
    paper = [p for p in every if p.method in fixed or p.data_size in sizes_run]
    return learned, fixed, sizes_run, paper, [p for p in every if p not in paper]


def time_groups(records: list[dict], n_books: int = 3) -> list[dict[str, Any]]:
    """What ``solve_times`` draws per (method, data size): ``method``, ``data_size``, ``ok_ms``
    (times of verified successes: the box), ``failed_ms`` (the crosses beside it), ``paper_ms``
    (the paper's mean time, or None)."""
    groups = method_groups(records)
    methods = list(dict.fromkeys(m for m, _, _ in groups))
    paper = {(p.method, p.data_size): p.avg_time_ms for p in paper_points(methods, n_books)}

    def ms(rr: list[dict]) -> list[float]:
        return [max(r["solve_time_s"] * 1e3, 1e-3) for r in rr]  # a log axis: no zero

    return [
        {
            "method": m,
            "data_size": s,
            "ok_ms": ms([r for r in recs if r["verified_success"]]),
            "failed_ms": ms([r for r in recs if not r["verified_success"]]),
            "paper_ms": paper.get((m, s)),
        }
        for m, s, recs in groups
    ]


def plot_success(records: list[dict], out: Path, n_books: int = 3) -> list[Path]:
    """``success_vs_data``: verified success [%] with Wilson 95 % intervals against data size
    (methods that learn; only the sizes run) and per method (those that do not), the paper's
    claimed figures as stars."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import PercentFormatter

    groups = method_groups(records)
    learned, fixed, sizes_run, paper, omitted = success_layout(records, n_books)
    panels = [p for p in (learned, fixed) if p]
    widths = [
        max(3.5, 1.2 + 1.3 * len(sizes_run)) if p is learned else max(2.5, 0.6 * len(p)) for p in panels
    ]
    fig, axes = plt.subplots(
        1, len(panels), figsize=(sum(widths) + 1.0, 4.6), squeeze=False, gridspec_kw={"width_ratios": widths},
    )  # fmt: skip
    axes = list(axes[0])
    handles: list[Any] = []
    if learned:
        ax = axes.pop(0)
        dodges = [1.035 ** (j - (len(learned) - 1) / 2) for j in range(len(learned))]  # on the log axis
        for j, m in enumerate(learned):
            pts = [(s, *_rate(recs)) for mm, s, recs in groups if mm == m]
            xs = np.array([p[0] for p in pts], dtype=float) * dodges[j]
            rate, lo, hi = (np.array([p[i] for p in pts]) for i in (1, 2, 3))
            st = method_style(m)
            ax.fill_between(xs, lo, hi, color=st["color"], alpha=0.12, linewidth=0)
            handles.append(
                ax.errorbar(
                    xs,
                    rate,
                    yerr=[rate - lo, hi - rate],
                    capsize=3,
                    markersize=6,
                    linewidth=1.6,
                    markerfacecolor="white" if j % 2 else st["color"],
                    label=m,
                    zorder=3,
                    **st,
                )  # fmt: skip
            )
            # a paper point just right of the method's own point, so neither hides the other
            for p in paper:
                if p.method == m:
                    _paper_mark(ax, p.data_size * dodges[j] * 1.025, p)
        ax.set_xscale("log")
        ax.set_xlim(sizes_run[0] * dodges[0] / 1.15, sizes_run[-1] * dodges[-1] * 1.2)
        ax.set_xticks(sizes_run, [str(t) for t in sizes_run])
        ax.minorticks_off()
        ax.set(xlabel="data size (solved training instances)", ylabel="verified success [%]")
        ax.set_title("methods that learn", fontsize=10)
    if fixed:
        ax = axes.pop(0)
        for i, m in enumerate(fixed):
            rate, lo, hi = _rate([r for mm, _, rr in groups if mm == m for r in rr])
            st = method_style(m)
            handles.append(
                ax.errorbar(
                    [i],
                    [rate],
                    yerr=[[rate - lo], [hi - rate]],
                    capsize=4,
                    markersize=7,
                    zorder=3,
                    label=f"{m} (no data)",
                    **{**st, "linestyle": "none"},
                )  # fmt: skip
            )
            for p in paper:
                if p.method == m:
                    _paper_mark(ax, i + 0.25, p)
        ax.set_xticks(range(len(fixed)), fixed, rotation=35, ha="right", fontsize=8)
        ax.set_xlim(-0.6, len(fixed) - 0.4)
        ax.set_title("methods without training data", fontsize=10)
        if not learned:
            ax.set_ylabel("verified success [%]")
    for ax in fig.axes:
        ax.set_ylim(-3, 103)
        ax.yaxis.set_major_formatter(PercentFormatter(100, decimals=0))
        ax.grid(alpha=0.3, axis="y" if ax is fig.axes[-1] and fixed else "both")
    for m in dict.fromkeys(p.method for p in paper):
        for bound in sorted({p.upper_bound for p in paper if p.method == m}):
            handles.append(_paper_handle(m, bound))
    n_values = sorted({len(recs) for _, _, recs in groups})
    fig.suptitle(
        f"Verified success, N = {n_books} (bars and bands: Wilson 95 % CI over n = "
        f"{'/'.join(map(str, n_values))} test instances)",
        fontsize=10,
    )
    fig.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7.5, frameon=False)
    if omitted:
        text = ", ".join(f"{p.method} at {p.data_size}" for p in omitted)
        fig.text(0.01, -0.02, f"The paper's points at data sizes not run are not drawn: {text}.",
                 fontsize=7, ha="left", va="top", wrap=True)  # fmt: skip
    fig.tight_layout()
    paths = _save(fig, out, "success_vs_data")
    plt.close(fig)
    return paths


def plot_times(records: list[dict], out: Path, n_books: int = 3) -> list[Path]:
    """``solve_times``: solve-time distributions [ms] of verified successes per (method, size), as
    the table's times; failed attempts as crosses beside them; our mean beside the paper's."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    groups = time_groups(records, n_books)
    fig, ax = plt.subplots(figsize=(max(5.0, 0.55 * len(groups) + 1.5), 4.6))
    jitter = np.random.default_rng(0)  # the crosses' spread: fixed, so a figure is reproducible
    labels, starred, failed_any = [], False, False
    for i, g in enumerate(groups, 1):
        m, s, ok, bad = g["method"], g["data_size"], g["ok_ms"], g["failed_ms"]
        colour = method_style(m)["color"]
        if ok:
            box = ax.boxplot([ok], positions=[i], patch_artist=True, widths=0.5, showfliers=True,
                             flierprops={"markersize": 3, "markeredgecolor": colour})  # fmt: skip
            box["boxes"][0].set(facecolor=colour, alpha=0.4)
            box["medians"][0].set(color="black")
            ax.plot(i, np.mean(ok), marker="D", markersize=5, markerfacecolor="white",
                    markeredgecolor="black", linestyle="none", zorder=6)  # fmt: skip
        if bad:
            xs = i + 0.34 + jitter.uniform(-0.05, 0.05, len(bad))
            ax.plot(xs, bad, marker="x", markersize=4, color=_FAILED, linestyle="none", alpha=0.7, zorder=4)
            failed_any = True
        value = g["paper_ms"]
        if value is not None:
            ax.plot(i - 0.34, value, marker="*", markersize=13, color=colour, markeredgecolor="black",
                    markeredgewidth=0.8, linestyle="none", zorder=10)  # fmt: skip
            starred = True
        name = f"{m} (data {s})" if _needs_data(m) else m
        labels.append(f"{name}\n{len(ok)} of {len(ok) + len(bad)} verified")
    ax.set_xticks(range(1, len(groups) + 1), labels)
    ax.set_xlim(0.4, len(groups) + 0.6)
    ax.set(ylabel="solve time [ms] (log scale)", yscale="log")
    ax.set_title(f"Solve times of verified successes, N = {n_books} (wall clock; failed attempts apart)",
                 fontsize=10)  # fmt: skip
    ax.tick_params(axis="x", labelsize=7, labelrotation=40)
    for label in ax.get_xticklabels():
        label.set_horizontalalignment("right")
    ax.grid(alpha=0.3, axis="y")
    handles: list[Any] = [
        Patch(facecolor="#bbbbbb", edgecolor="black", label="verified successes: quartiles, median, 1.5 IQR"),
        Line2D([], [], marker="D", markersize=5, markerfacecolor="white", markeredgecolor="black",
               linestyle="none", label="our mean over verified successes"),
    ]  # fmt: skip
    if failed_any:
        handles.append(Line2D([], [], marker="x", color=_FAILED, linestyle="none",
                              label="failed attempts (not in the boxes)"))  # fmt: skip
    for m in dict.fromkeys(g["method"] for g in groups if g["paper_ms"] is not None):
        handles.append(Line2D([], [], marker="*", markersize=12, color=method_style(m)["color"],
                              markeredgecolor="black", linestyle="none",
                              label=f"paper's {m}: mean time"))  # fmt: skip
    if starred:
        handles.append(Line2D([], [], linestyle="none",
                              label="(the paper's: KNITRO / Gurobi on an i7-7800X,\n"
                              "another solver and CPU: compare with our mean)"))  # fmt: skip
    fig.legend(handles=handles, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7.5, frameon=False)
    fig.tight_layout()
    paths = _save(fig, out, "solve_times")
    plt.close(fig)
    return paths


def _book_handles() -> list[Any]:
    from matplotlib.patches import Patch

    from bookshelf_env.render import BOOK_COLOURS

    return [
        Patch(
            facecolor=np.array(BOOK_COLOURS["stored"]) / 255, edgecolor="black", label="stored books 0..N-1"
        ),
        Patch(facecolor=np.array(BOOK_COLOURS["in_hand"]) / 255, edgecolor="black", label="book in hand, N"),
    ]


def _before_title(r: dict) -> str:
    data = f", data size {r['data_size']}" if _needs_data(r["method"]) else ""
    return f"seed {r['seed']}{data}\nbefore (book in hand above)"


def plot_shelves(records: list[dict], out: Path, pictures: int = 3) -> list[Path]:
    """Per method, ``shelves_<m>`` (up to ``pictures`` verified placements, before and after) and
    ``failures_<m>`` (up to ``pictures`` failed ones, before and after, with their violations)."""
    import matplotlib.pyplot as plt

    from bookshelf_env import Instance
    from bookshelf_env.render import render_scene

    paths: list[Path] = []
    if pictures < 1:
        return paths
    for method in dict.fromkeys(m for m, _, _ in method_groups(records)):
        mine = [r for r in records if r["method"] == method]
        solved = [r for r in mine if r["verified_success"]][:pictures]
        if solved:
            fig, axes = plt.subplots(2, len(solved), figsize=(3.0 * len(solved), 5.4), squeeze=False)
            for before, after, r in zip(axes[0], axes[1], solved, strict=True):
                inst = Instance.from_dict(r["instance"])
                before.imshow(render_scene(inst, key=False))
                before.set_title(_before_title(r), fontsize=7)
                after.imshow(render_scene(inst, np.array(r["placement"]), key=False))
                after.set_title(f"after: verified, cost {r['cost']:.0f} px²", fontsize=7)
                for ax in (before, after):
                    ax.axis("off")
            fig.suptitle(f"{method}: solved shelves, before and after (cost: the stored books' squared "
                         "displacement)", fontsize=8)  # fmt: skip
            fig.legend(handles=_book_handles(), loc="lower center", ncol=2, fontsize=7, frameon=False,
                       bbox_to_anchor=(0.5, -0.02))  # fmt: skip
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


def failure_title(r: dict) -> str:
    """What happened to a failed record, in words: no placement, or rejected by verify (and what
    the solver claimed)."""
    if r.get("placement") is None:
        return f"no placement returned (solver status: {r.get('solver_status', '?')})"
    claimed = "the solver claimed success" if r.get("solver_success") else "the solver claimed failure"
    return f"rejected by verify ({claimed})"


def _plot_failures(method: str, failed: list[dict], out: Path) -> list[Path]:
    import textwrap

    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from bookshelf_env import Instance, verify
    from bookshelf_env.render import VIOLATION_COLOURS, VIOLATION_MARKS, render_scene

    fig, axes = plt.subplots(len(failed), 2, figsize=(7.0, 2.9 * len(failed)), squeeze=False)
    kinds: set[str] = set()
    for (before, after), r in zip(axes, failed, strict=True):
        inst = Instance.from_dict(r["instance"])
        before.imshow(render_scene(inst, key=False))
        before.set_title(_before_title(r), fontsize=8)
        if r.get("placement") is None:
            after.text(0.5, 0.5, "no placement returned", ha="center", va="center", fontsize=9,
                       transform=after.transAxes)  # fmt: skip
            caption = "the solver returned nothing"
        else:
            placement = np.array(r["placement"])
            # physics="always" so a geometric failure also shows where physics would move the books
            verdict = verify(inst, placement, physics="always")
            after.imshow(render_scene(inst, placement, verdict, key=False))
            kinds |= {v.kind for v in verdict.violations}
            judged = r.get("violations") or [str(v) for v in verdict.violations]
            caption = "; ".join(judged) or "no violation named"
        after.set_title("after: " + failure_title(r).replace(" (", "\n(", 1), fontsize=8)
        after.set_xlabel("\n".join(textwrap.wrap(caption, 60)), fontsize=7)
        for ax in (before, after):
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(
        f"{method}: failed answers and the verifier's violations (listed under each; rings: where the "
        "stability test\nmoved the books, run here even where the geometry already failed)",
        fontsize=8,
    )
    handles = _book_handles() + [
        Patch(
            facecolor="white",
            edgecolor=np.array(VIOLATION_COLOURS[k]) / 255,
            linewidth=2,
            label=VIOLATION_MARKS[k],
        )  # fmt: skip
        for k in VIOLATION_COLOURS
        if k in kinds
    ]
    fig.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.0, 0.95), fontsize=7, frameon=False)
    fig.tight_layout()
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
