"""An evaluation sweep as a benchmark: ``bookplace.evaluation.evaluate`` run by the harness, so its
headline rows (per method, data size and labels: verified, claimed by the paper's rule, median and
p99 time over verified queries) carry the machine, load and commit of the run that made them.

The records, tables, figures and ``fidelity.md`` go to ``--folder`` as ``evaluate.py --out`` would
write them (a rerun resumes; a record is reused only when its identity matches). ``--fidelity``
runs every Table I row of the paper with its variants and our departures; ``--readme`` also writes
the fidelity table between the README's results markers.

    python benchmarks/run.py evaluate --fidelity --jobs 2 --folder runs/fidelity --readme README.md \\
        --out benchmarks/results/fidelity-2026-12-20.jsonl
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from harness import Row, share, suite

from bookplace.evaluation import EvalConfig, evaluate
from bookplace.evaluation.fidelity import fidelity_methods
from bookplace.evaluation.tables import method_groups


@dataclass(frozen=True)
class Args:
    folder: Path = field(default=Path("runs/fidelity"), metadata={"help": "evaluate.py --out folder"})
    methods: tuple[str, ...] = field(
        default=(), metadata={"help": "policy ids (empty with --fidelity: its own)"}
    )
    fidelity: bool = field(
        default=False, metadata={"help": "every Table I row, its variants, our departures"}
    )
    sizes: tuple[int, ...] = field(default=(100, 500, 1000), metadata={"help": "training sizes"})
    n_test: int = field(default=400, metadata={"help": "test instances"})
    label: str = field(default="mpcc", metadata={"help": "training labels: mpcc or best"})
    jobs: int = field(default=1, metadata={"help": "worker processes"})
    data_dir: Path = field(default=Path("runs/data"), metadata={"help": "cache of data and learners"})
    readme: Path | None = field(default=None, metadata={"help": "write the fidelity table into this file"})

    def __post_init__(self) -> None:
        if not self.methods and not self.fidelity:
            raise ValueError("evaluate needs --methods or --fidelity")


@suite("evaluate", Args)
def run(args: Args) -> list[Row]:
    """Per (method, data size, labels): verified, claimed by the paper's rule, median / p99 time."""
    config = EvalConfig(
        out=args.folder,
        methods=args.methods or fidelity_methods(),
        sizes=args.sizes,
        n_test=args.n_test,
        label=args.label,
        jobs=args.jobs,
        data_dir=args.data_dir,
        readme=args.readme,
        fidelity=args.fidelity,
    )
    records = evaluate(config)
    rows: list[Row] = []
    for method, size, recs in method_groups(records):
        p = {"method": method, "data": size, "label": recs[0].get("label") or args.label if size else "mpcc"}
        ok = [r["solve_time_s"] * 1e3 for r in recs if r["verified_success"]]
        claimed = sum(bool(r.get("any_candidate_claimed", r["solver_success"])) for r in recs)
        rows += [
            share("verified", sum(bool(r["verified_success"]) for r in recs), len(recs), **p),
            share("claimed_any", claimed, len(recs), **p),
            Row("median", float(np.median(ok)) if ok else None, "ms", p),
            Row("p99", float(np.percentile(ok, 99)) if ok else None, "ms", p),
        ]
    return rows
