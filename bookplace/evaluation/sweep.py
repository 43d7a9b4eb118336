"""The sweep: every (method, data size) on the test set, records appended to ``results.jsonl`` as
they come (a rerun resumes: a record is reused when its identity matches), then the summary table
and the figures.

The chunks run in this process (``jobs=1``), in worker processes (``jobs>1``), or as Ray tasks
(``backend="ray"``: :mod:`bookplace.evaluation.distributed`); the records are the same, and only this
process writes them.

Success is never a solver's status: every record's ``verified_success`` comes from
``bookshelf_env.verify``.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from tqdm import tqdm

from bookplace.cluster import import_ray, join_ray
from bookplace.evaluation.chunks import CHUNK, Job, learner_for, policy_for, run_chunk
from bookplace.evaluation.config import EvalConfig
from bookplace.evaluation.distributed import ray_chunks, worker_env
from bookplace.evaluation.fidelity import README_END, README_START, write_fidelity
from bookplace.evaluation.figures import write_plots
from bookplace.evaluation.identity import (
    changed_inputs,
    env_id,
    identity_hash,
    identity_inputs,
)
from bookplace.evaluation.records import InputError, load_done, record_key, reference_objectives
from bookplace.evaluation.report import write_report
from bookplace.evaluation.shift import shift_references, shift_rows, write_shift
from bookplace.evaluation.tables import summarise, write_summary
from bookplace.evaluation.testset import test_set
from bookplace.evaluation.training import (
    artifact_meta,
    trained_learner,
)
from bookplace.policies.registry import (
    available_policies,
    policy_spec,
)
from bookplace.workers import pool_map
from bookshelf_env import Instance
from bookshelf_env.distributions import test_distribution
from learners.files import write_atomically


def run(args: EvalConfig, stats: dict[str, Any] | None = None) -> list[dict]:
    """Evaluate every (method, size) on the test set, appending to results.jsonl as it goes.

    With ``backend="ray"`` the cluster is joined (or a private Ray started) first, before any
    labelling or fitting, and the chunks run as Ray tasks; the driver alone writes the records.
    ``stats``, when given, is filled with the Ray tasks' timings
    (:func:`bookplace.evaluation.distributed.ray_chunks`).

    Raises:
        bookplace.cluster.ClusterError: the Ray cluster cannot be joined, or a task was lost for good.
        ImportError: ``backend="ray"`` without Ray (the ``cluster`` extra).
    """
    methods = args.methods or tuple(available_policies())
    if args.learner_path is not None:
        for method in methods:
            learner = trained_learner(args, method)  # a mismatched artifact fails here, before any work
        if not getattr(learner, "finished_", True):
            trained = len(learner.history_)
            print(
                f"note: --learner-path {args.learner_path} is an unfinished fit (the best of {trained} "
                "epochs trained so far; train.py fit --epochs-this-call): its records are of that network"
            )
        sizes: tuple[int, ...] = (artifact_meta(args)["data_size"],)
    else:
        sizes = args.sizes
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"--out {args.out} cannot be made: {e.strerror or e}") from None
    # the cluster is joined before anything is shown or labelled: one that cannot be reached is one line
    started_ray = args.backend == "ray" and join_ray(args.ray_address, args.jobs, worker_env())
    try:
        tests = test_set(args)  # a bad Θ file fails here, before any record is written
        return _sweep(args, methods, sizes, tests, stats)
    finally:
        if started_ray:
            import_ray().shutdown()


def _sweep(
    args: EvalConfig,
    methods: tuple[str, ...],
    sizes: tuple[int, ...],
    tests: list[tuple[int, Instance]],
    stats: dict[str, Any] | None,
) -> list[dict]:
    path = args.out / "results.jsonl"
    if args.overwrite and path.exists():
        path.unlink()
    done = load_done(path)
    # Rewrite what survived, so a torn line from an interrupted run cannot linger.
    write_atomically(path, "".join(json.dumps(r) + "\n" for r in done.values()))
    jobs: list[Job] = []
    learners: dict[tuple[str, int], Any] = {}  # the Ray backend's, fitted here once and shipped
    identities: dict[tuple[str, int], str] = {}
    known = load_identities(args.out)
    for method in methods:
        spec = policy_spec(method)
        if (args.jobs > 1 or args.backend == "ray") and not spec.portable:
            raise ValueError(
                f"method {method!r} was registered with a factory worker processes cannot import: register "
                "it by import path (register_policy(name, 'package.module:function')) or use --jobs 1 "
                "with --backend process"
            )
        if spec.needs_before_scene and args.theta_file is not None:
            print(f"skipping {method}: it reads the before-scene, which a Θ file does not carry")
            continue
        for size in sizes if spec.needs_data else (0,):
            inputs = identity_inputs(args, spec, size)  # labels the training data first, if missing
            identity = identities[(method, size)] = identity_hash(inputs)
            known[identity] = inputs
            report_stale(method, size, identity, inputs, done.values(), known)
            todo = [(s, i.to_dict()) for s, i in tests if (method, size, s, identity) not in done]
            if todo and spec.needs_data and args.backend == "ray":
                learners[(method, size)] = learner_for(args, method, size)  # fitted once, for every worker
            elif todo and spec.needs_data and args.jobs > 1:
                policy_for(args, method, size, identity)  # data and learners are made (and cached) once, here
            jobs += [(args, spec, size, todo[k : k + CHUNK], identity) for k in range(0, len(todo), CHUNK)]
    write_identities(args.out, known)
    total = sum(len(j[3]) for j in jobs)
    if args.backend == "ray":
        chunks = ray_chunks(jobs, learners, stats)
    elif args.jobs == 1:
        chunks = map(run_chunk, jobs)
    else:
        chunks = pool_map(run_chunk, jobs, args.jobs)
    with open(path, "a") as sink, tqdm(total=total, desc="evaluate", unit="solve") as bar:
        for recs in chunks:
            fresh = [r for r in recs if record_key(r) not in done]  # a chunk run twice counts once
            # one write per chunk, flushed to the disk before it counts as done: a killed driver
            # leaves at most a torn last line, which the next run drops and recomputes
            sink.write("".join(json.dumps(rec) + "\n" for rec in fresh))
            sink.flush()
            os.fsync(sink.fileno())
            for rec in fresh:
                done[record_key(rec)] = rec
            bar.update(len(recs))
    wanted = {s for s, _ in tests}
    return [
        r
        for r in done.values()
        if r["seed"] in wanted and r.get("identity") == identities.get((r["method"], r["data_size"]))
    ]


def evaluate_shifts(args: EvalConfig) -> list[dict]:
    """One sweep per test distribution into ``--out/<name>`` (each with its own summary, figures and
    report), then ``shift.md``, ``shift.csv`` and ``shift.png`` in ``--out``: every method against the
    shift. Returns every distribution's records."""
    runs: dict[str, list[dict]] = {}
    for name in args.test_distribution:
        print(f"== test distribution {name}: {test_distribution(name).description}")
        runs[name] = evaluate(replace(args, out=args.out / name, test_distribution=(name,)))
    header = summary_header(args.model, args.env, args.test_distribution).replace(
        "# Evaluation summary", "# Against the shift"
    )
    table = write_shift(
        shift_rows(runs, args.n_books, shift_references(args.reference, runs)), args.out, header
    )
    print(
        "\n"
        + table
        + f"\n\nwrote {args.out}/shift.md, shift.csv and shift.png (and each distribution's folder)"
    )
    return [r for records in runs.values() for r in records]


IDENTITIES_FILE = "identities.json"  # identity -> its inputs, for every identity a run in --out used


def load_identities(out: Path) -> dict[str, Any]:
    """The identities a folder's earlier runs recorded (empty when there are none or it is unreadable)."""
    try:
        known = json.loads((out / IDENTITIES_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return known if isinstance(known, dict) else {}


def write_identities(out: Path, known: dict[str, Any]) -> None:
    write_atomically(out / IDENTITIES_FILE, json.dumps(known, sort_keys=True))


def report_stale(
    method: str, size: int, identity: str, inputs: dict, records: Any, known: dict[str, Any]
) -> None:
    """Say so when ``--out`` holds records of ``method`` at ``size`` made under other settings or on
    other data: they stay in results.jsonl, are not reused, and are computed anew (never mixed)."""
    stale: dict[str | None, int] = {}
    for r in records:
        if r["method"] == method and r["data_size"] == size and r.get("identity") != identity:
            stale[r.get("identity")] = stale.get(r.get("identity"), 0) + 1
    for old, count in stale.items():
        if old in known:
            changed = changed_inputs(known[old], inputs)
            more = f" and {len(changed) - 6} more" if len(changed) > 6 else ""
            why = "changed: " + ", ".join(changed[:6]) + more
        else:
            why = "made before this folder recorded its settings (an older version or another default)"
        at = f" at data size {size}" if size else ""
        print(
            f"note: {count} stored records of {method}{at} were made under other settings ({why}); they "
            "are kept in results.jsonl but not reused: computing anew"
        )


def summary_header(model: str = "paper", env: str = "v0", distributions: tuple[str, ...] = ("paper",)) -> str:
    """The lines above summary.md's table: when, where, which commit, which command, which model and
    which verifier."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip()
    except OSError:
        commit = ""
    return (
        f"# Evaluation summary\n\n{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{platform.machine()}, {os.cpu_count()} cores, commit {commit or 'unknown'}\n\n"
        f"Command: `python {' '.join(sys.argv)}`\n\n"
        f"Model rows: `{model}` (`--model`; `paper` is the paper's Table I setting). "
        f"Judged by {env_id(env)}'s verifier (`--env {env}`). "
        f"Test distribution: {', '.join(f'`{test_distribution(d).id}`' for d in distributions)} "
        "(`--test-distribution`; training data are the paper's).\n\n"
    )


def check_report_inputs(args: EvalConfig) -> None:
    """The files the summary needs after the run, checked before it (a run of hours must not end in
    a missing ``--reference`` folder)."""
    for folder in args.reference:
        if not (Path(folder) / "results.jsonl").is_file():
            raise InputError(f"--reference {folder}: no results.jsonl there (an evaluate.py --out folder)")
    if args.readme is not None:
        text = Path(args.readme).read_text() if Path(args.readme).is_file() else ""
        if README_START not in text or README_END not in text:
            raise InputError(
                f"--readme {args.readme} must be a file with the lines {README_START} and {README_END} "
                "(the table goes between them)"
            )


def evaluate(args: EvalConfig) -> list[dict]:
    """Run the sweep (or, with ``summary_only``, read its records), write the tables and figures
    into ``args.out`` and print the table; returns the records summarised.

    Raises:
        InputError: a ``--reference`` folder without records, or a ``--readme`` without the results
            markers (both found before any work), or a bad input file.
    """
    check_report_inputs(args)
    if len(args.test_distribution) > 1:
        return evaluate_shifts(args)
    if args.summary_only:
        # the last record written per (method, size, seed): a folder rerun with other settings
        # holds the older ones too
        latest = {
            (r["method"], r["data_size"], r["seed"]): r
            for r in load_done(args.out / "results.jsonl").values()
        }
        records = [r for r in latest.values() if not args.methods or r["method"] in args.methods]
        if not records:
            raise InputError(f"no records in {args.out / 'results.jsonl'} to summarise")
    else:
        records = run(args)
    rows = summarise(records, args.n_books, reference_objectives(args.reference, records))
    table = write_summary(
        rows, args.out, summary_header(args.model, args.env, args.test_distribution), args.n_books
    )
    write_plots(records, args.out, args.n_books, args.pictures)
    fidelity = write_fidelity(records, args.out, args.n_books, args.readme)
    write_report(records, rows, args.out, args, args.pictures)
    print(table)
    if fidelity:
        print("\n" + fidelity)
    print(
        f"\nwrote {args.out}/results.jsonl, summary.md, summary.csv, the figures (PNG and PDF) and "
        "report.html (all of it on one page, opens offline)"
    )
    return records
