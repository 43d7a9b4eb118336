"""The N sweep: each method at N = 3 … 8 stored books, and how its time per query grows with N.

For every N, ``bookplace.evaluation.evaluate`` runs the methods into ``--folder/nN`` (a rerun
resumes; records are reused by identity), trained on the first ``--size`` rows of labels from
several starts (``runs/data/nN_best``, made on demand: ``train.py generate --label best
--n-books N``). Rows per (method, N): verified, the safety net's share, median and p99 ms over
every query. Per method, the growth of the median with N fitted two ways over the N run, as a
power law (median ∝ N^k) and as an exponential (median ∝ e^{rN}), each with its R² on log time.
The figure ``--folder/time_against_n.png`` (and .pdf) draws median and p99 against N per method
with the power-law fit.

    python benchmarks/run.py n_sweep --ns 3 4 5 6 7 8 --jobs 2 \\
        --out benchmarks/results/n_sweep-2026-12-23.jsonl
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookplace.evaluation import EvalConfig, evaluate

METHODS = ("knn_exact", "knn_miqp_exact", "coco_miqp_exact", "knn_mpcc")


@dataclass(frozen=True)
class Args:
    ns: tuple[int, ...] = field(default=(3, 4, 5, 6, 7, 8), metadata={"help": "stored books N"})
    methods: tuple[str, ...] = field(default=METHODS, metadata={"help": "policy ids"})
    size: int = field(default=1000, metadata={"help": "training rows (labels from several starts)"})
    n_test: int = field(default=400, metadata={"help": "test instances per N"})
    jobs: int = field(default=1, metadata={"help": "worker processes"})
    folder: Path = field(default=Path("runs/n_sweep"), metadata={"help": "evaluate.py --out root (nN below)"})
    data_dir: Path = field(default=Path("runs/data"), metadata={"help": "cache of data and learners"})

    def __post_init__(self) -> None:
        if not self.ns or any(not 2 <= n <= 8 for n in self.ns):
            raise ValueError(f"n_sweep --ns takes N in 2..8 (the env's range), got {self.ns}")
        if self.size < 1 or self.n_test < 1:
            raise ValueError(f"n_sweep needs size >= 1 and n_test >= 1, got {self.size}, {self.n_test}")


def growth(ns: list[int], times: list[float]) -> dict[str, float]:
    """Least-squares fits of log(time) on log(N) (power k) and on N (rate r), with their R²."""
    n, logt = np.asarray(ns, dtype=float), np.log(np.asarray(times, dtype=float))
    out: dict[str, float] = {}
    for name, x in (("power", np.log(n)), ("exp", n)):
        slope, icpt = np.polyfit(x, logt, 1)
        resid = logt - (slope * x + icpt)
        total = float(np.sum((logt - logt.mean()) ** 2))
        out[name] = float(slope)
        out[f"{name}_r2"] = 1.0 - float(np.sum(resid**2)) / total if total > 0 else 1.0
        out[f"{name}_intercept"] = float(icpt)
    return out


def _plot(
    table: dict[str, dict[int, tuple[float, float]]], fits: dict[str, dict[str, float]], out: Path, size: int
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bookplace.evaluation.figures import method_style

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for method, per_n in table.items():
        ns = sorted(per_n)
        style = method_style(method)
        color = style.get("color")
        med = [per_n[n][0] for n in ns]
        p99 = [per_n[n][1] for n in ns]
        k = fits[method]
        line = ax.plot(ns, med, "o-", color=color, label=f"{method}: median ∝ N^{k['power']:.2f}")[0]
        ax.plot(ns, p99, "^:", color=line.get_color(), alpha=0.6)
        grid = np.linspace(min(ns), max(ns), 50)
        ax.plot(
            grid, np.exp(k["power_intercept"]) * grid ** k["power"], "-", color=line.get_color(), alpha=0.25
        )
    ax.set_yscale("log")
    ax.set_xlabel("stored books N")
    ax.set_ylabel("ms per query (every query; ▲ p99)")
    ax.set_title(f"Time per query against N (labels from several starts, {size} rows)")
    ax.set_xticks(sorted({n for per_n in table.values() for n in per_n}))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    for ext in ("png", "pdf"):
        fig.savefig(out / f"time_against_n.{ext}", dpi=120)
    plt.close(fig)


@suite("n_sweep", Args)
def run(args: Args) -> list[Row]:
    """Per (method, N): verified, safety-net share, median / p99 ms; per method: the growth fits."""
    rows: list[Row] = []
    table: dict[str, dict[int, tuple[float, float]]] = {m: {} for m in args.methods}
    for n in args.ns:
        config = EvalConfig(
            out=args.folder / f"n{n}",
            methods=args.methods,
            sizes=(args.size,),
            n_test=args.n_test,
            n_books=n,
            label="best",
            jobs=args.jobs,
            data_dir=args.data_dir,
            pictures=0,
        )
        records = evaluate(config)
        for method in args.methods:
            recs = [r for r in records if r["method"] == method]
            ms = [r["solve_time_s"] * 1e3 for r in recs]
            p = {"method": method, "n_books": n, "data": args.size}
            rows += [
                share("verified", sum(bool(r["verified_success"]) for r in recs), len(recs), **p),
                share("safety_net", sum(bool(r.get("fallback_used")) for r in recs), len(recs), **p),
                Row("median", float(np.median(ms)), "ms", {**p, "over": "every query"}),
                Row("p99", float(np.percentile(ms, 99)), "ms", {**p, "over": "every query"}),
            ]
            table[method][n] = (float(np.median(ms)), float(np.percentile(ms, 99)))
    fits = {}
    for method, per_n in table.items():
        ns = sorted(per_n)
        if len(ns) >= 2:
            fits[method] = growth(ns, [per_n[n][0] for n in ns])
            for key in ("power", "power_r2", "exp", "exp_r2"):
                rows.append(Row(f"growth_{key}", fits[method][key], "", {"method": method, "ns": list(ns)}))
    if len(args.ns) >= 2:
        _plot(table, fits, args.folder, args.size)
    return rows
