"""Benchmark sweep: methods × training sizes × a fixed seeded test set, beside the paper's Table I.

    python evaluate.py --quick --out runs/quick          # a few minutes on 2 cores
    python evaluate.py --out runs/full                   # 400 test instances, every method
    python evaluate.py --methods knn_mpcc --learner-path runs/learners/knn_n3   # a trained artifact

Writes into --out: results.jsonl (one record per method, data size and instance; a rerun resumes
where it stopped), summary.md and summary.csv (success as judged by ``verify`` with its Wilson 95 %
interval, beside the solver's own claim, times in ms, objective, trials, and the paper's numbers),
and figures as PNG and PDF (success against data size with the paper's points, solve times, solved
and failed shelves: :mod:`policies.report`). Success is never a solver's status: every record's
``verified_success`` comes from ``bookshelf_env.verify``.

A thin command line over the library: the methods are the policies of :mod:`policies`
(``policies.available_policies()``; add one with ``policies.register_policy``, by import path for
``--jobs 2``), training data comes from :func:`learners.dataset.solved_training_set` (or a
fitted learner from ``--learner-path``), the tables and figures from :mod:`policies.report`; this
script parses arguments and keeps the files.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from bookshelf_env import (
    TEST_SEED_OFFSET,
    TOLERANCE_PRESETS,
    GeneratorConfig,
    Instance,
    Tolerances,
    sample_instance,
    verify,
)
from policies import available_policies, fitted_learner, make_policy, policy_spec, report
from policies.cli import add_dataclass_arguments, dataclass_values
from policies.registry import PolicySpec, add_spec, learner_artifact, learner_cache, takes_option
from solvers.model import MODEL_PROFILES, ModelConfig
from solvers.result import SolveResult

# --quick runs these (every method a few minutes can afford); Bonmin and CoCo are left to full runs.
QUICK_METHODS = (
    "constructive",
    "mpcc_zero",
    "mpcc_manual",
    "mpcc_constructive",
    "admm",
    "knn_mpcc",
    "knn_miqp",
    "knn_exact",
)


class InputError(ValueError):
    """A bad input file (Θ file, results.jsonl): reported as one line and exit 2."""


@dataclass(frozen=True)
class Args:
    """Command-line arguments (each field is a flag of the same name)."""

    out: Path = field(default=Path("runs/eval"), metadata={"help": "output folder (results.jsonl resumes)"})
    methods: tuple[str, ...] = field(
        default=(), metadata={"help": "policy ids (see policies.available_policies()); empty: all"}
    )
    sizes: tuple[int, ...] = field(
        default=(100, 500, 1000),
        metadata={"help": "training sizes (solved instances) of data-driven methods"},
    )
    n_test: int = field(default=400, metadata={"help": "test instances"})
    n_books: int = field(default=3, metadata={"help": "stored books N (the shelf is derived from it)"})
    seed: int = field(default=0, metadata={"help": "test seeds are TEST_SEED_OFFSET + seed + i"})
    theta_file: Path | None = field(
        default=None, metadata={"help": "evaluate on Θ rows of a .npy/.json/.csv file instead"}
    )
    data_dir: Path = field(
        default=Path("runs/data"), metadata={"help": "cache of training data and learners"}
    )
    jobs: int = field(default=1, metadata={"help": "worker processes"})
    quick: bool = field(
        default=False, metadata={"help": "20 instances, 100 training instances, the quick methods"}
    )
    pictures: int = field(default=3, metadata={"help": "solved shelves drawn per method"})
    mpcc_strategy: str = field(
        default="",
        metadata={
            "help": "MPCC strategy of every MPCC method (policies.pipelines.MPCC_STRATEGIES: ipopt, uno, "
            "uno_then_ipopt, ...); empty: each method's default (the paper's rows: ipopt). Records "
            "carry it, and it is part of a record's identity: a rerun with another strategy computes anew"
        },
    )
    model: str = field(
        default="paper",
        metadata={
            "help": "the MIBLP's rows for every solver: paper (the paper's rows, Table I) or physical "
            "(real lean contacts, friction, a centre-of-mass margin: solvers.model.ModelConfig.physical). "
            "Recorded in every result and part of its identity"
        },
    )
    env: str = field(
        default="v0",
        metadata={
            "help": "the verifier's version that judges every placement: v0 (BookPlace-v0, the default) "
            "or v1 (BookPlace-v1: the verifier's ties settled, bookshelf_env.Tolerances.v1). Recorded in "
            "every result and part of its identity; a policy's own verify calls (cascades, ranking) stay v0"
        },
    )
    label: str = field(
        default="mpcc",
        metadata={
            "help": "training labels of the data-driven methods: mpcc (the manual-guess MPCC, the paper's) "
            "or best (the cheapest verified of several starts, train.py generate --label best); cached "
            "in <data-dir>/n<N>_<label>"
        },
    )
    reference: tuple[Path, ...] = field(
        default=(),
        metadata={
            "help": "other evaluate.py --out folders whose verified records (same N, seed and Θ) count "
            "toward each instance's best known objective, the reference of the summary's gap column"
        },
    )
    summary_only: bool = field(
        default=False, metadata={"help": "no solving: summarise what results.jsonl in --out holds"}
    )
    overwrite: bool = field(
        default=False, metadata={"help": "start --out afresh instead of resuming its results.jsonl"}
    )
    learner_path: Path | None = field(
        default=None,
        metadata={
            "help": "evaluate this learner artifact (train.py fit --out DIR) instead of fitting one: "
            "--methods must name data-driven methods that use its kind of learner, --n-books its N; "
            "the records' data size is the artifact's, --sizes is ignored"
        },
    )

    def __post_init__(self) -> None:
        known = available_policies()
        unknown = [m for m in self.methods if m not in known]
        if unknown:
            raise ValueError(f"unknown method(s) {unknown}; available: {known}")
        for flag, value in (("--n-test", self.n_test), ("--jobs", self.jobs)):
            if value < 1:
                raise ValueError(f"{flag} must be >= 1, got {value}")
        if self.pictures < 0:
            raise ValueError(f"--pictures must be >= 0, got {self.pictures}")
        try:
            GeneratorConfig(n_books=self.n_books)
        except ValueError as e:
            raise ValueError(f"--n-books {self.n_books} is refused by the generator: {e}") from None
        if self.seed < 0:
            raise ValueError(
                f"--seed must be >= 0, got {self.seed}: test seeds are TEST_SEED_OFFSET + seed + i and must "
                f"stay at or above TEST_SEED_OFFSET = {TEST_SEED_OFFSET}, apart from the training seeds"
            )
        if any(s < 1 for s in self.sizes):
            raise ValueError(f"--sizes must be positive, got {self.sizes}")
        if self.learner_path is not None:
            plain = [m for m in self.methods if not policy_spec(m).needs_data]
            if not self.methods or plain:
                raise ValueError(
                    "--learner-path needs --methods naming data-driven methods only (e.g. knn_mpcc for a "
                    f"train.py fit --learner knn artifact), got {list(self.methods) or 'none'}"
                    + (f"; {plain} use no learner" if plain else "")
                )
        if self.model not in MODEL_PROFILES:
            raise ValueError(f"--model must be one of {MODEL_PROFILES}, got {self.model!r}")
        if self.label not in ("mpcc", "best"):
            raise ValueError(f"--label must be mpcc or best, got {self.label!r}")
        if self.env not in TOLERANCE_PRESETS:
            raise ValueError(f"--env must be one of {sorted(TOLERANCE_PRESETS)}, got {self.env!r}")
        if self.mpcc_strategy:
            from policies.pipelines import check_strategy

            try:
                check_strategy(self.mpcc_strategy)
            except ValueError as e:
                raise ValueError(f"--mpcc-strategy: {e}") from None


def parse_args(argv: list[str] | None = None) -> Args:
    """Map the Args dataclass to argparse flags."""
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_dataclass_arguments(parser, Args)
    values = dataclass_values(parser.parse_args(argv), Args)
    if values["quick"]:
        values["n_test"] = min(values["n_test"], 20)
        values["sizes"] = (100,)
        values["methods"] = values["methods"] or QUICK_METHODS
    return Args(**values)


# ---- test set -------------------------------------------------------------------------------


def test_set(args: Args) -> list[tuple[int, Instance]]:
    """(seed, instance) pairs: generated from fixed seeds, or rebuilt from a Θ file (seed = row)."""
    cfg = GeneratorConfig(n_books=args.n_books)
    if args.theta_file is not None:
        thetas = load_thetas(args.theta_file, args.n_books)
        out = []
        for i, t in enumerate(thetas[: args.n_test]):
            try:
                out.append((i, Instance.from_theta(t, cfg.resolved_shelf)))
            except ValueError as e:
                raise InputError(f"{args.theta_file} row {i} is not a valid Θ: {e}") from None
        return out
    seeds = [TEST_SEED_OFFSET + args.seed + i for i in range(args.n_test)]
    return [(s, sample_instance(np.random.default_rng(s), cfg)) for s in tqdm(seeds, desc="test set")]


def load_thetas(path: Path, n_books: int | None = None) -> np.ndarray:
    """Θ vectors, one per row, from .npy, .json (list of lists) or .csv.

    Raises:
        InputError: the file is missing, unreadable, not numbers, not finite, or its rows are not
            5N + 2 long (for ``n_books`` = N if given).
    """
    if path.suffix not in (".npy", ".json", ".csv"):
        raise InputError(f"--theta-file must be .npy, .json or .csv, got {path}")
    try:
        if path.suffix == ".npy":
            thetas = np.asarray(np.load(path, allow_pickle=False), dtype=float)
        elif path.suffix == ".json":
            thetas = np.array(json.loads(path.read_text()), dtype=float)
        else:
            thetas = np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError, TypeError) as e:  # missing file, bad JSON/CSV/npy, ragged rows
        raise InputError(f"--theta-file {path} cannot be read as rows of numbers: {e}") from None
    if thetas.ndim != 2 or (thetas.shape[1] - 2) % 5 or thetas.shape[1] < 7:
        raise InputError(f"--theta-file {path} must hold rows of 5N + 2 numbers, got shape {thetas.shape}")
    if n_books is not None and thetas.shape[1] != 5 * n_books + 2:
        raise InputError(
            f"--theta-file {path} has rows of {thetas.shape[1]} numbers; --n-books {n_books} needs "
            f"{5 * n_books + 2}"
        )
    bad = np.flatnonzero(~np.isfinite(thetas).all(axis=1))
    if bad.size:
        raise InputError(f"--theta-file {path} row {bad[0]} holds a non-finite value (NaN or inf)")
    return thetas


# ---- running ---------------------------------------------------------------------------------


def record(
    method: str,
    size: int,
    seed: int,
    inst: Instance,
    result: SolveResult,
    solver: str,
    tolerances: Tolerances | None = None,
) -> dict:
    """One results.jsonl record, with success decided by verify (with ``tolerances``; None: v0's)."""
    verdict = verify(inst, result.placement, tolerances) if result.placement is not None else None
    return {
        "method": method,
        "data_size": size,
        "n_books": inst.n_books,
        "seed": seed,
        "theta": inst.theta.tolist(),
        "instance": inst.to_dict(),
        "placement": None if result.placement is None else np.asarray(result.placement).tolist(),
        "verified_success": bool(verdict is not None and verdict.success),
        "solver_success": bool(result.found),
        "any_candidate_claimed": bool(result.extras.get("any_claimed", result.found)),
        "fallback_used": bool(result.extras.get("fallback_used", False)),
        "fallback_stage": int(result.extras.get("fallback_stage", 0)),
        "solver_status": result.status,
        "objective": None if verdict is None else verdict.objective,
        "cost": None if verdict is None else verdict.cost,
        "solve_time_s": result.wall_time,
        "solver_time_s": result.solver_time,
        "trials": result.trials,
        "solver": solver,
        "mpcc_strategy": result.extras.get("mpcc_strategy"),  # None for methods without an MPCC
        "time_split_s": result.extras.get("time_split"),
        "violations": [] if verdict is None else [str(v) for v in verdict.violations],
    }


CHUNK = 5  # instances per unit of work: the granularity of progress and of resuming
# per process: each (method, size, run identity) is built once; the identity keeps a policy of
# another N, training set, strategy, artifact or factory from being reused by a later main() call
_POLICIES: dict[tuple[str, int, str], Any] = {}


def training_dir(args: Args) -> Path:
    """Where the training data of N and ``--label`` are cached (``<data-dir>/n3_mpcc``, ...)."""
    return args.data_dir / f"n{args.n_books}_{args.label}"


def training_data(args: Args, size: int):
    """The first ``size`` solved rows of the cached dataset of N and ``--label`` (labelled on demand)."""
    from learners.dataset import solved_training_set

    return solved_training_set(training_dir(args), size, args.n_books, args.jobs, args.label)


def artifact_meta(args: Args) -> dict[str, Any]:
    """The meta.json of ``--learner-path`` (its data size and checksum).

    Raises:
        InputError: the folder holds no readable learner artifact.
    """
    from learners.base import META_FILE

    path = args.learner_path / META_FILE
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise InputError(
            f"--learner-path {args.learner_path} holds no readable learner artifact ({e}); expected the "
            "folder train.py fit --out wrote (meta.json and arrays.npz)"
        ) from None
    if not isinstance(meta, dict) or not isinstance(meta.get("data_size"), int):
        raise InputError(f"--learner-path: {path} is not a learner artifact's meta (no integer data_size)")
    return meta


def trained_learner(args: Args, method: str):
    """The ``--learner-path`` artifact loaded for ``method``, checked to fit it and N.

    Raises:
        InputError: no artifact there, or one of another learner kind, N or candidate setting.
    """
    from learners.base import ArtifactError

    try:
        return learner_artifact(method, args.learner_path, args.n_books)
    except (ArtifactError, FileNotFoundError) as e:
        raise InputError(f"--learner-path: {e} (--methods {method}, --n-books {args.n_books})") from None


def policy_for(args: Args, method: str, size: int, identity: str):
    """The method's policy for ``size``, built once per process and run ``identity`` (run_identity,
    computed once by the caller); slow learners are cached on disk."""
    spec = policy_spec(method)
    key = (method, size, identity)
    if key not in _POLICIES:
        learner = None
        if spec.needs_data and args.learner_path is not None:
            learner = trained_learner(args, method)
        elif spec.needs_data:
            # a cached artifact is loaded (an old pickle one refitted, never read); the training
            # data are labelled only when a fit is needed
            # the paper's MPCC labels keep the cache folder they always had; other labels get their own
            root = args.data_dir / "learners" / ("" if args.label == "mpcc" else args.label)
            path = learner_cache(method, root, args.n_books, size)
            learner = fitted_learner(
                method, lambda: training_data(args, size), path, n_books=args.n_books, refit_legacy=True
            )
        options = {}
        if args.mpcc_strategy and takes_option(method, "mpcc_strategy"):
            options["mpcc_strategy"] = args.mpcc_strategy
        _POLICIES[key] = make_policy(
            method, n_books=args.n_books, learner=learner, model=args.model, **options
        )
    return _POLICIES[key]


def _run_chunk(job: tuple[Args, PolicySpec, int, list[tuple[int, dict]], str]) -> list[dict]:
    args, spec, size, items, identity = job
    if spec.name not in available_policies():
        add_spec(spec)  # a worker process learns an entry registered by import path in the parent
    policy = policy_for(args, spec.name, size, identity)
    tolerances = Tolerances.preset(args.env)
    out = []
    for seed, inst_dict in items:
        inst = Instance.from_dict(inst_dict)
        rec = record(spec.name, size, seed, inst, policy.solve(inst), spec.solver, tolerances)
        if args.learner_path is not None and spec.needs_data:
            rec["learner_path"] = str(args.learner_path)
        out.append({**rec, "model": args.model, "env": env_id(args.env), "identity": identity})
    return out


def run_identity(args: Args, spec: PolicySpec) -> str:
    """A hash of what decides a record's answer besides its seed and data size: the policy's
    factory and learner, N, the verifier's tolerances, the env version and where the instances
    come from. A rerun into the same --out reuses a record only when its identity matches."""
    from dataclasses import asdict

    def name(target: Any) -> str | None:
        if target is None or isinstance(target, str):
            return target
        return f"{getattr(target, '__module__', '?')}:{getattr(target, '__qualname__', repr(target))}"

    what = {
        "method": spec.name,
        "factory": name(spec.factory),
        "learner": name(spec.learner),
        "n_books": args.n_books,
        "tolerances": asdict(Tolerances.preset(args.env)),
        "env": env_id(args.env),
        "instances": str(args.theta_file) if args.theta_file is not None else "seeds",
        "training_data": str(training_dir(args)) if spec.needs_data else None,
        "mpcc_strategy": args.mpcc_strategy if takes_option(spec.name, "mpcc_strategy") else None,
        "model": asdict(ModelConfig.profile(args.model)),
    }
    if args.learner_path is not None and spec.needs_data:  # a given artifact: its arrays decide
        what["training_data"] = None
        what["learner_artifact"] = artifact_meta(args)["arrays_sha256"]
    blob = json.dumps(what, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def env_id(version: str) -> str:
    """The env id whose verifier a ``--env`` version names ("v0" -> "BookPlace-v0")."""
    from bookshelf_env import ENV_ID, ENV_ID_V1

    return {"v0": ENV_ID, "v1": ENV_ID_V1}[version]


def _key(rec: dict) -> tuple:
    return (rec["method"], rec["data_size"], rec["seed"], rec.get("identity"))


RECORD_KEYS = ("method", "data_size", "seed", "verified_success", "solver_success", "solve_time_s")


def load_done(path: Path) -> dict[tuple, dict]:
    """Records already written, by (method, size, seed, identity); a torn last line is dropped.

    Raises:
        InputError: a line other than an unterminated last one is not a record.
    """
    done: dict[tuple, dict] = {}
    if not path.exists():
        return done
    text = path.read_text()
    lines = text.splitlines()
    for number, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            if number == len(lines) and not text.endswith("\n"):
                continue  # torn by a killed run
            raise InputError(f"{path} line {number} is not JSON ({e}): fix or delete the line") from None
        missing = [k for k in RECORD_KEYS if k not in rec] if isinstance(rec, dict) else list(RECORD_KEYS)
        if missing:
            raise InputError(f"{path} line {number} is not a result record: it lacks {missing}")
        done[_key(rec)] = rec
    return done


def reference_records(folders: tuple[Path, ...], records: list[dict]) -> list[dict]:
    """The records of the ``folders``' results.jsonl on the instances of ``records``: matched on N,
    seed and Θ (so another test set never counts) and on the env whose verifier judged them (a
    looser verifier's success is not a best known for a stricter one).

    Raises:
        InputError: a folder without results.jsonl.
    """
    from bookshelf_env import ENV_ID

    def env(r: dict) -> str:
        return r.get("env", ENV_ID)  # records before the env field were judged by v0's verifier

    seen = {(r["n_books"], r["seed"]): (r["theta"], env(r)) for r in records}
    same: list[dict] = []
    for folder in folders:
        path = Path(folder) / "results.jsonl"
        if not path.exists():
            raise InputError(f"--reference {folder}: no results.jsonl there (an evaluate.py --out folder)")
        same += [
            r for r in load_done(path).values() if seen.get((r["n_books"], r["seed"])) == (r["theta"], env(r))
        ]
    return same


def reference_objectives(folders: tuple[Path, ...], records: list[dict]) -> dict[int, float]:
    """seed -> the lowest verified objective of :func:`reference_records`."""
    return {seed: best for (_, seed), best in report.best_known(reference_records(folders, records)).items()}


def run(args: Args) -> list[dict]:
    """Evaluate every (method, size) on the test set, appending to results.jsonl as it goes."""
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
    tests = test_set(args)  # a bad Θ file fails here, before anything is written
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "results.jsonl"
    if args.overwrite and path.exists():
        path.unlink()
    done = load_done(path)
    # Rewrite what survived, so a torn line from an interrupted run cannot linger.
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in done.values()))
    os.replace(tmp, path)
    jobs = []
    identities = {}
    for method in methods:
        spec = policy_spec(method)
        identity = identities[method] = run_identity(args, spec)
        if args.jobs > 1 and not spec.portable:
            raise ValueError(
                f"method {method!r} was registered with a factory worker processes cannot import: register "
                "it by import path (register_policy(name, 'package.module:function')) or use --jobs 1"
            )
        if spec.needs_before_scene and args.theta_file is not None:
            print(f"skipping {method}: it reads the before-scene, which a Θ file does not carry")
            continue
        for size in sizes if spec.needs_data else (0,):
            todo = [(s, i.to_dict()) for s, i in tests if (method, size, s, identity) not in done]
            if todo and spec.needs_data and args.jobs > 1:
                policy_for(args, method, size, identity)  # data and learners are made (and cached) once, here
            jobs += [(args, spec, size, todo[k : k + CHUNK], identity) for k in range(0, len(todo), CHUNK)]
    total = sum(len(j[3]) for j in jobs)
    with open(path, "a") as sink, tqdm(total=total, desc="evaluate", unit="solve") as bar:
        if args.jobs == 1:
            chunks = map(_run_chunk, jobs)
        else:
            import multiprocessing as mp

            from learners.workers import die_with_parent

            ctx = mp.get_context("spawn")
            pool = ctx.Pool(args.jobs, initializer=die_with_parent, initargs=(os.getpid(),))
            chunks = pool.imap_unordered(_run_chunk, jobs)
        for recs in chunks:
            for rec in recs:
                sink.write(json.dumps(rec) + "\n")
                done[_key(rec)] = rec
            sink.flush()
            bar.update(len(recs))
        if args.jobs > 1:
            pool.close()
    wanted = {s for s, _ in tests}
    return [
        r
        for r in done.values()
        if r["seed"] in wanted and r["method"] in identities and r.get("identity") == identities[r["method"]]
    ]


# ---- summary (the tables and figures are policies.report's) -------------------------------------


def summary_header(model: str = "paper", env: str = "v0") -> str:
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
        f"Judged by {env_id(env)}'s verifier (`--env {env}`).\n\n"
    )


def main(argv: list[str] | None = None) -> None:
    from learners.dataset import DatasetMismatchError

    try:
        args = parse_args(argv)
    except ValueError as e:  # a bad flag value: one line and the usage exit code, no traceback
        print(f"evaluate.py: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    try:
        _main(args)
    except (InputError, DatasetMismatchError) as e:  # a bad input file: likewise
        print(f"evaluate.py: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def _main(args: Args) -> None:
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
    rows = report.summarise(records, args.n_books, reference_objectives(args.reference, records))
    table = report.write_summary(rows, args.out, summary_header(args.model, args.env))
    report.write_plots(records, args.out, args.n_books, args.pictures)
    print(table)
    print(f"\nwrote {args.out}/results.jsonl, summary.md, summary.csv and the figures (PNG and PDF)")


if __name__ == "__main__":
    main()
