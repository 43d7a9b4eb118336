"""Labels from several starts (issue 18): verified share, which start wins, cost, throughput.

    python train.py generate --label best --n 1000 --jobs 1 --out runs/data/n3_best
    python benchmarks/best_labels.py runs/data/n3_best --mpcc runs/data/n3_mpcc
    python benchmarks/best_labels.py --interleave 200 --n-books 3     # mpcc vs best, same seeds

Reads a ``--label best`` dataset (and its ``generate_args.json``, written by ``train.py
generate``) and prints a Markdown summary: the share of rows with a verified label (Wilson 95 %
interval), each start's own verified share and wins, how often a win is by more than the tie
(``tie_px2``) over every other verified start, how often the label is the constructive placement
(the exact start's safety net) or carries MPCC multipliers, the cost the best label saves over the
manual-guess MPCC where both verify (objectives of one instance differ by exactly their costs: the
dropped constant depends on Θ only), and rows/s per core of the last ``train.py generate`` call on
the directory. With ``--mpcc DIR`` the stored MPCC labels of the same seeds are compared (their
``success`` column), and whether the best run's own ``mpcc_manual`` verdicts agree with them.

``--interleave K`` times one row of each label (``bookplace.collect.label_instance``: generation,
solves, verifies, pinned QP) on seeds 0..K-1 in one process, alternating which label goes first,
so both see the same load on a shared machine; rows/s/core is 1 / the mean.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout before an installed copy

from bookplace.evaluation.tables import wilson_interval  # noqa: E402
from learners.dataset import load  # noqa: E402


def _rate(k: int, n: int) -> str:
    lo, hi = wilson_interval(k, n)
    return f"{k}/{n} = {100 * k / n:.2f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def summary(best_dir: Path, mpcc_dir: Path | None = None) -> str:
    """The Markdown summary of a best-labelled dataset (module docstring)."""
    data = load(best_dir, allow_partial=True)
    if not data.starts:
        raise ValueError(f"{best_dir} is not a --label best dataset (its spec has no 'best' entry)")
    n, starts = len(data), data.starts
    tie = data.meta["spec"]["best"]["tie_px2"]
    ok, obj = data["start_success"], data["start_objective"]
    won = np.array([starts.index(str(s)) for s in data["label_start"]])
    lines = [
        f"rows {n} (seeds {data['seed'].min()}..{data['seed'].max()}, N = {data.meta['spec']['n_books']})",
        f"verified label: {_rate(int(data['success'].sum()), n)}",
        "",
        "| start | verified alone | wins | wins by > tie | mean time ms |",
        "|---|---|---|---|---|",
    ]
    for j, name in enumerate(starts):
        others = np.where(ok, obj, np.inf)
        others[:, j] = np.inf
        clear = (won == j) & data["success"] & (obj[:, j] < others.min(axis=1) - tie)
        lines.append(
            f"| {name} | {100 * ok[:, j].mean():.2f} % | {int((won == j).sum())} | {int(clear.sum())} | "
            f"{1e3 * data['start_time'][:, j].mean():.1f} |"
        )
    net = data["start_fallback"][np.arange(n), won]
    duals = np.all(np.isfinite(data["lam_x"]), axis=1)
    lines += [
        "",
        f"label is the constructive placement (safety net): {int(net.sum())} ({100 * net.mean():.2f} %)",
        f"label carries MPCC multipliers: {int(duals.sum())} ({100 * duals.mean():.2f} %)",
    ]
    if "mpcc_manual" in starts:
        m = starts.index("mpcc_manual")
        both = ok[:, m] & data["success"]
        saved = obj[both, m] - data["objective"][both]
        lines.append(
            f"cost saved over mpcc_manual where it verifies ({int(both.sum())} rows): mean "
            f"{saved.mean():.1f} px², cheaper by > tie on {int((saved > tie).sum())}"
        )
    lines.append(f"label wall clock: mean {1e3 * data['solve_time'].mean():.1f} ms per row")
    args_path = best_dir / "generate_args.json"
    if args_path.exists():
        record = json.loads(args_path.read_text())
        s, jobs = record["summary"], record["args"]["jobs"]
        lines.append(
            f"throughput (last generate, {s['rows_written']} rows, {s['seconds']:.0f} s, jobs {jobs}, "
            f"backend {record['args']['backend']}): {s['rows_per_s']:.2f} rows/s, "
            f"{s['rows_per_s'] / jobs:.2f} rows/s/core"
        )
    if mpcc_dir is not None:
        old = load(mpcc_dir, allow_partial=True)
        index = {int(s): i for i, s in enumerate(old["seed"])}
        rows = [index[int(s)] for s in data["seed"] if int(s) in index]
        if len(rows) != n:
            raise ValueError(f"{mpcc_dir} lacks {n - len(rows)} of the best dataset's seeds")
        stored = old["success"][rows]
        lines.append(f"stored mpcc labels, same seeds: verified {_rate(int(stored.sum()), n)}")
        if "mpcc_manual" in starts:
            agree = int((stored == ok[:, starts.index("mpcc_manual")]).sum())
            lines.append(f"this run's mpcc_manual verdicts agree with the stored ones on {agree}/{n}")
    return "\n".join(lines)


def interleaved(n_books: int, n_seeds: int) -> str:
    """Per-row wall clock of the mpcc and best labels on the same seeds, alternating (docstring)."""
    from bookplace.collect import label_instance

    for label in ("mpcc", "best"):  # build each label's solvers before timing
        label_instance(0, n_books, label)
    times: dict[str, list[float]] = {"mpcc": [], "best": []}
    for seed in range(n_seeds):
        for label in ("mpcc", "best") if seed % 2 == 0 else ("best", "mpcc"):
            start = time.perf_counter()
            label_instance(seed, n_books, label)
            times[label].append(time.perf_counter() - start)
    lines = [f"interleaved, N = {n_books}, seeds 0..{n_seeds - 1}, one process:"]
    for label, ts in times.items():
        lines.append(
            f"  {label}: mean {1e3 * np.mean(ts):.1f} ms, median {1e3 * np.median(ts):.1f} ms per row, "
            f"{1 / np.mean(ts):.2f} rows/s/core"
        )
    lines.append(f"  best / mpcc time per row: {np.mean(times['best']) / np.mean(times['mpcc']):.2f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("best", type=Path, nargs="?", help="a train.py generate --label best directory")
    parser.add_argument("--mpcc", type=Path, default=None, help="an mpcc-labelled dataset to compare")
    parser.add_argument("--interleave", type=int, default=0, help="time both labels on this many seeds")
    parser.add_argument("--n-books", type=int, default=3, help="N for --interleave")
    ns = parser.parse_args(argv)
    if ns.best is None and ns.interleave < 1:
        parser.error("give a best dataset directory, or --interleave K")
    if ns.best is not None:
        print(summary(ns.best, ns.mpcc))
    if ns.interleave >= 1:
        print(interleaved(ns.n_books, ns.interleave))
    return 0


if __name__ == "__main__":
    sys.exit(main())
