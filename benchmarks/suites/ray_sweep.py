"""evaluate.py on Ray (issue 31): the same records as the process backend, records per second at 1
and 2 CPUs for a data-driven method with the share of time outside the solves, and on a local
cluster of two nodes (1 CPU each, ``ray start``) a complete sweep, then a lost node and a resume.

Identity: ``--identity-methods`` × ``--n-test`` by the process backend at 1 process is the
reference; the process backend at 2 processes and Ray at 1 and 2 CPUs (a private Ray) are compared
with it field by field, timings left out (``bookplace.evaluation.records.untimed``): how many
records are equal in every other field, and the largest placement difference.

Scaling: ``--method`` × ``--n-test`` into a fresh folder per run (the learner fitted once, cached
data). Records per second over the sweep's wall clock from the first submission to the last record
(Ray's start and the driver's fit excluded); outside the solves = 1 − Σ solve_time_s / (wall × CPUs),
split into the tasks' own time outside ``policy.solve`` (building the policy, verify, the record)
and the rest (scheduling, transfer, idle CPUs).

    python benchmarks/run.py ray_sweep --out benchmarks/results/ray_sweep-2026-12-23.jsonl
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from harness import ROOT, Row, suite

from bookplace.evaluation import EvalConfig
from bookplace.evaluation.records import untimed
from bookplace.evaluation.sweep import run as sweep


@dataclass(frozen=True)
class Args:
    method: str = field(default="knn_mpcc", metadata={"help": "the data-driven method timed"})
    identity_methods: tuple[str, ...] = field(
        default=("constructive", "mpcc_constructive", "knn_exact"),
        metadata={"help": "methods whose records are compared across backends"},
    )
    n_test: int = field(default=40, metadata={"help": "test instances"})
    size: int = field(default=20, metadata={"help": "training size (solved rows) of the data-driven ones"})
    folder: Path = field(default=Path("runs/ray_sweep"), metadata={"help": "scratch folder (emptied)"})
    kill_after: int = field(default=10, metadata={"help": "records written before a node is killed"})

    def __post_init__(self) -> None:
        if self.n_test < 5 or self.size < 1 or not self.identity_methods or self.kill_after < 1:
            raise ValueError(
                "ray_sweep needs n_test >= 5, size >= 1, identity methods and kill_after >= 1, got "
                f"{self.n_test}, {self.size}, {self.identity_methods}, {self.kill_after}"
            )


def _records(path: Path) -> dict[tuple, dict]:
    out: dict[tuple, dict] = {}
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a torn last line
        out.setdefault((rec["method"], rec["data_size"], rec["seed"]), []).append(rec)
    return out


def _compare(ref: dict, got: dict) -> tuple[int, float]:
    """(records equal in every non-timing field, largest |Δ placement| in px) against ``ref``."""
    same, worst = 0, 0.0
    for key, recs in ref.items():
        a, b = untimed(recs[0]), untimed(got[key][0])
        same += a == b
        if a["placement"] is not None and b["placement"] is not None:
            worst = max(worst, float(np.max(np.abs(np.subtract(a["placement"], b["placement"])))))
    return same, worst


def _config(args: Args, out: str, methods: tuple[str, ...], **kw: Any) -> EvalConfig:
    return EvalConfig(methods=methods, sizes=(args.size,), n_test=args.n_test, pictures=0,
                      data_dir=args.folder / "data", out=args.folder / out, **kw)  # fmt: skip


def _timed(args: Args, out: str, backend: str, cpus: int, address: str | None = None) -> list[Row]:
    stats: dict[str, Any] = {}
    kw = (
        {"backend": backend, "jobs": cpus}
        if address is None
        else {"backend": backend, "ray_address": address}
    )
    start = time.perf_counter()
    records = sweep(_config(args, out, (args.method,), **kw), stats)
    total = time.perf_counter() - start
    wall = stats.get("wall_s", total)  # the process backend: its whole call (the fit is cached by then)
    solve = sum(r["solve_time_s"] for r in records)
    p = {"backend": backend, "cpus": cpus, "method": args.method, "where": "cluster" if address else "local"}
    rows = [
        Row("records_per_s", len(records) / wall, "1/s", p),
        Row("outside_solves", 1 - solve / (wall * cpus), "share", p),
        Row("wall", wall, "s", p),
        Row("call", total, "s", p),
    ]
    if "tasks" in stats:
        task = sum(t["task_s"] for t in stats["tasks"])
        build = sum(t["build_s"] for t in stats["tasks"])
        rows += [
            Row("in_tasks_not_solving", (task - solve) / (wall * cpus), "share", p),
            Row("outside_tasks", 1 - task / (wall * cpus), "share", p),
            Row("policy_build", build, "s", p),
            Row("policies_built", sum(t["built"] for t in stats["tasks"]), "", p),
            Row("workers", len({t["pid"] for t in stats["tasks"]}), "", p),
        ]
    return rows


def _command(args: Args, out: str, address: str) -> list[str]:
    return [sys.executable, str(ROOT / "evaluate.py"), "--methods", args.method, "--sizes", str(args.size),
            "--n-test", str(args.n_test), "--pictures", "0", "--data-dir", str(args.folder / "data"),
            "--out", str(args.folder / out), "--backend", "ray", "--ray-address", address]  # fmt: skip


def _said(stderr: str) -> str:
    """The driver's own message lines (``evaluate.py: ...``), without its progress bars."""
    lines = stderr.replace("\r", "\n").splitlines()
    return " ".join(line for line in lines if line.startswith("evaluate.py:"))


def _lost_node(args: Args, cluster: Any, reference: dict) -> list[Row]:
    """Sweep on the cluster, SIGKILL node 1 once ``kill_after`` records are written, let the driver
    end, resume; every record must be there once."""
    path = args.folder / "lost_node" / "results.jsonl"
    proc = subprocess.Popen(_command(args, "lost_node", cluster.address), stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    while proc.poll() is None and (not path.exists() or len(path.read_text().splitlines()) < args.kill_after):
        time.sleep(0.1)
    at_kill = len(path.read_text().splitlines()) if path.exists() else 0
    cluster.kill_node(1)
    _, err = proc.communicate(timeout=1800)
    before = path.read_text().splitlines()
    resumed = subprocess.run(_command(args, "lost_node", cluster.address), capture_output=True, text=True)
    after = path.read_text().splitlines()
    recs = _records(path)
    p = {"method": args.method, "n_test": args.n_test}
    same, worst = _compare(reference, recs)
    return [
        Row("records_at_kill", at_kill, "", p),
        Row("driver_exit_after_kill", proc.returncode, "", {**p, "said": _said(err)}),
        Row("records_before_resume", len(before), "", p),
        Row("resume_exit", resumed.returncode, "", p),
        Row("resume_kept_prefix", int(after[: len(before)] == before), "bool", p),
        Row("records_after_resume", len(after), "", p),
        Row("missing", sum(1 for k in reference if k not in recs), "", p),
        Row("duplicates", sum(len(v) - 1 for v in recs.values()), "", p),
        Row("equal_to_process", same, "", p),
        Row("max_placement_diff", worst, "px", p),
    ]


@suite("ray_sweep", Args)
def run(args: Args) -> list[Row]:
    """Ray backend vs process: identical records, records/s at 1 and 2 CPUs, a lost node and a resume."""
    from bookplace.cluster import LocalCluster

    shutil.rmtree(args.folder, ignore_errors=True)
    rows: list[Row] = []
    # ---- identity: every non-timing field against the process backend at 1 process ----
    ref = None
    for name, backend, cpus in (
        ("p1", "process", 1),
        ("p2", "process", 2),
        ("r1", "ray", 1),
        ("r2", "ray", 2),
    ):
        sweep(_config(args, f"identity_{name}", args.identity_methods, backend=backend, jobs=cpus))
        got = _records(args.folder / f"identity_{name}" / "results.jsonl")
        ref = ref or got
        same, worst = _compare(ref, got)
        p = {
            "backend": backend,
            "cpus": cpus,
            "methods": " ".join(args.identity_methods),
            "n_test": args.n_test,
        }
        rows += [
            Row("records", sum(map(len, got.values())), "", p),
            Row("equal_to_process_1", same, "", p),
            Row("max_placement_diff", worst, "px", p),
        ]
    # ---- scaling: a data-driven method at 1 and 2 CPUs, both backends ----
    sweep(_config(args, "warm", (args.method,)))  # labels and fits once; the lost node's reference
    reference = _records(args.folder / "warm" / "results.jsonl")
    for cpus in (1, 2):
        rows += _timed(args, f"process_{cpus}", "process", cpus)
        rows += _timed(args, f"ray_{cpus}", "ray", cpus)
    # ---- a local cluster of two nodes, 1 CPU each ----
    with LocalCluster(cpus=(1, 1)) as cluster:
        rows += _timed(args, "cluster", "ray", 2, cluster.address)
        rows += _lost_node(args, cluster, reference)
    return rows
