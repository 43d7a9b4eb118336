"""``train.py``'s command line: ``generate`` labelled datasets, ``fit`` learners, ``export-minari``
solver rollouts. Each subcommand has one frozen dataclass of arguments; every field is a flag
(``--field-name``) with its comment as help; bad input is one line on stderr and exit 2."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bookplace.commands.flags import OneLineParser, add_dataclass_arguments, dataclass_values
from bookplace.workers import WorkerError
from learners.files import check_output_folder

USAGE = """Offline data generation and learner training from the command line (CleanRL-style script).

    python train.py generate --n 5000 --out runs/data/n3_mpcc            # MPCC labels, 2 processes
    python train.py generate --n 200 --label miqp --out runs/data/n3_miqp  # full-MIQP labels (slow)
    python train.py generate --n 1000 --label best --out runs/data/n3_best # best of several starts
    python train.py generate --n 5000 --out runs/data/n3_mpcc --backend ray
    python train.py generate --n 5000 --out runs/data/n3_mpcc --backend ray --ray-address auto  # ray start
    python train.py fit --learner knn --data runs/data/n3_mpcc            # -> runs/learners/knn_n3
    python train.py fit --learner bc --data runs/data/n3_mpcc             # -> runs/learners/bc_n3 (3 members)
    python train.py fit --learner coco --data runs/data/n3_mpcc --size 1000 --out runs/learners/coco_1000
    python train.py export-minari --data runs/data/n3_mpcc --dataset-id bookplace/n3-mpcc-v0
    python train.py export-minari --method mpcc_constructive --n 200 --dataset-id bookplace/n3-cmpcc-v0

Each subcommand has one frozen dataclass of arguments; every field is a flag (``--field-name``)
with its comment as help. A run writes its config and git commit next to its results
(``meta.json`` and ``generate_args.json`` in the output directory). Re-running the same command
resumes: finished shards are kept and only missing ones are solved.
"""


@dataclass(frozen=True)
class GenerateArgs:
    """Arguments of ``train.py generate``."""

    out: str = field(default="runs/data/n3_mpcc", metadata={"help": "output directory (created; resumed)"})
    n: int = field(
        default=1000, metadata={"help": "rows (instances): seeds seed_start .. seed_start + n - 1"}
    )
    n_books: int = field(default=3, metadata={"help": "N stored books"})
    label: str = field(
        default="mpcc",
        metadata={
            "help": "label source: mpcc (fast), miqp (SCIP, slow) or best (the cheapest verified of "
            "several starts: MPCC from the manual and constructive guesses, exact re-solve)"
        },
    )
    seed_start: int = field(default=0, metadata={"help": "first seed; training seeds stay below 1_000_000"})
    shard_size: int = field(default=50, metadata={"help": "rows per atomically written shard"})
    jobs: int = field(default=2, metadata={"help": "worker processes (or Ray CPUs)"})
    backend: str = field(
        default="process", metadata={"help": "process (default) or ray (needs the cluster extra)"}
    )
    ray_address: str | None = field(
        default=None,
        metadata={"help": "with --backend ray: auto or host:port joins a running cluster (ray start)"},
    )
    miqp_time_limit: float = field(default=60.0, metadata={"help": "s per instance with --label miqp"})
    max_shards: int | None = field(default=None, metadata={"help": "stop after this many new shards"})
    no_progress: bool = field(default=False, metadata={"help": "no tqdm progress bar"})

    def __post_init__(self) -> None:
        check_output_folder(self.out, "--out")


@dataclass(frozen=True)
class FitArgs:
    """Arguments of ``train.py fit``."""

    learner: str = field(default="knn", metadata={"help": "knn, coco or bc"})
    data: str = field(default="runs/data/n3_mpcc", metadata={"help": "a dataset made by train.py generate"})
    out: str | None = field(
        default=None,
        metadata={
            "help": "artifact folder (meta.json, arrays.npz); evaluate.py --learner-path reads it. Default: "
            "runs/learners/<learner>_n<N> (knn --target binaries: knn_binaries_n<N>), N the dataset's"
        },
    )
    size: int | None = field(default=None, metadata={"help": "use the first SIZE solved rows (None: all)"})
    target: str = field(
        default="x", metadata={"help": "knn only: x (MPCC warm starts) or binaries (pinned QP)"}
    )
    seed: int = field(default=0, metadata={"help": "training seed (coco, bc)"})
    ensemble: int = field(
        default=3,
        metadata={
            "help": "bc only: independently seeded members (3: what the bc_mpcc and bc_direct methods fit)"
        },
    )
    epochs_this_call: int | None = field(
        default=None,
        metadata={
            "help": "coco only: end this call after this many epochs, saving the best epoch so far "
            "(meta.json marks it unfinished); rerunning resumes from the checkpoint in --out; 0 saves "
            "the checkpoint's best epoch as it stands (a fit that was interrupted)"
        },
    )

    def __post_init__(self) -> None:
        if self.out is not None:
            check_output_folder(self.out, "--out")
        if self.epochs_this_call is not None and (self.learner != "coco" or self.epochs_this_call < 0):
            raise ValueError(
                f"--epochs-this-call needs --learner coco and a count >= 0, got {self.epochs_this_call!r} "
                f"with --learner {self.learner}"
            )
        if self.learner not in ("knn", "coco", "bc"):
            raise ValueError(f"--learner must be knn, coco or bc, got {self.learner!r}")
        if self.size is not None and self.size < 1:
            raise ValueError(f"--size must be >= 1, got {self.size}")
        if self.target not in ("x", "binaries"):
            raise ValueError(f"--target must be x or binaries, got {self.target!r}")
        if self.ensemble < 1:
            raise ValueError(f"--ensemble must be >= 1, got {self.ensemble}")

    def out_dir(self, n_books: int) -> Path:
        """``--out``, or the default named by the learner kind (and knn's target) and N."""
        if self.out is not None:
            return Path(self.out)
        kind = "knn_binaries" if self.learner == "knn" and self.target == "binaries" else self.learner
        return Path("runs/learners") / f"{kind}_n{n_books}"


@dataclass(frozen=True)
class ExportArgs:
    """Arguments of ``train.py export-minari`` (needs the minari extra)."""

    dataset_id: str = field(
        default="bookplace/n3-mpcc-v0", metadata={"help": "Minari id: (namespace/)name-v<version>"}
    )
    data: str | None = field(
        default="runs/data/n3_mpcc", metadata={"help": "replay this dataset's stored solver placements"}
    )
    method: str | None = field(
        default=None, metadata={"help": "instead, roll out this policy (e.g. mpcc_constructive)"}
    )
    n: int | None = field(
        default=None, metadata={"help": "episodes (default: every stored row; 100 with --method)"}
    )
    seed_start: int = field(default=0, metadata={"help": "first seed with --method"})
    size: int = field(default=1000, metadata={"help": "training size of a data-driven --method"})
    only_success: bool = field(
        default=False, metadata={"help": "with --data: only rows the verifier accepted"}
    )
    data_path: str | None = field(
        default=None, metadata={"help": "Minari datasets root (default: $MINARI_DATASETS_PATH or ~/.minari)"}
    )
    overwrite: bool = field(default=False, metadata={"help": "replace an existing dataset of this id"})

    def __post_init__(self) -> None:
        if self.data_path is not None:
            check_output_folder(self.data_path, "--data-path")
        if self.n is not None and self.n < 1:
            raise ValueError(f"--n must be >= 1, got {self.n}")
        if self.seed_start < 0 or self.size < 1:
            raise ValueError("--seed-start must be >= 0 and --size >= 1")


SUBCOMMANDS: dict[str, type] = {"generate": GenerateArgs, "fit": FitArgs, "export-minari": ExportArgs}


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="train.py", description=USAGE)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, cls in SUBCOMMANDS.items():
        add_dataclass_arguments(sub.add_parser(name, help=cls.__doc__, description=cls.__doc__), cls)
    return parser


def generate(args: GenerateArgs) -> dict[str, Any]:
    """Generate (or resume) a labelled dataset; prints and returns the summary."""
    from bookplace.collect import GenerationConfig
    from bookplace.collect import generate as run

    config = GenerationConfig(
        n=args.n,
        n_books=args.n_books,
        label=args.label,
        seed_start=args.seed_start,
        shard_size=args.shard_size,
        jobs=args.jobs,
        backend=args.backend,
        ray_address=args.ray_address,
        miqp_time_limit=args.miqp_time_limit,
        max_shards=args.max_shards,
        progress=not args.no_progress,
    )
    out = Path(args.out)
    summary = run(config, out)
    record = {
        "args": dataclasses.asdict(args),
        "summary": summary,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (out / "generate_args.json").write_text(json.dumps(record, indent=2))
    print(json.dumps(summary))
    return summary


def fit(args: FitArgs) -> Path:
    """Fit a learner on the solved rows of a dataset and save it; returns the artifact folder."""
    from learners.dataset import load

    data = load(args.data, allow_partial=True)
    out = args.out_dir(int(data.meta["spec"]["n_books"]))
    if args.epochs_this_call == 0 and not (out / "checkpoint.pt").exists():
        raise ValueError(f"--epochs-this-call 0 saves a checkpoint, and {out} holds none")
    try:
        train = data.solved(args.size)
    except ValueError as e:
        raise ValueError(f"{args.data}: {e} (--size {args.size})") from None
    rows = len(train.theta)
    start = time.perf_counter()
    if args.learner == "knn":
        from learners.knn import KNNConfig, KNNProposer

        learner = KNNProposer(KNNConfig(target=args.target)).fit(train)
    elif args.learner == "coco":
        from learners.coco import CoCoConfig, CoCoProposer

        learner = CoCoProposer(CoCoConfig(seed=args.seed)).fit_to(
            out, train, progress=True, stop_after=args.epochs_this_call
        )
    else:
        from learners.bc import BCConfig, BCProposer

        learner = BCProposer(BCConfig(seed=args.seed, ensemble=args.ensemble)).fit(train)
    if args.learner != "coco":  # fit_to saved it already
        learner.save(out)
    (out / "fit_args.json").write_text(
        json.dumps(
            {"args": dataclasses.asdict(args), "rows": rows, "seconds": time.perf_counter() - start},
            indent=2,
        )
    )
    what = f"bc ({args.ensemble}-member ensemble)" if args.learner == "bc" else args.learner
    print(f"fitted {what} on {rows} solved rows in {time.perf_counter() - start:.1f} s -> {out}")
    if not getattr(learner, "finished_", True):
        print(
            f"unfinished: epochs trained so far {len(learner.history_)} (the artifact is the best of them); "
            "rerun the same command to continue from the checkpoint"
        )
    return out


def export_minari(args: ExportArgs) -> Any:
    """Write solver rollouts as a Minari dataset; returns the ``MinariDataset``."""
    from learners.minari_export import export_dataset, export_rollouts, policy_actor

    if args.method is not None:
        from bookplace import make_policy, policy_spec

        spec = policy_spec(args.method)  # raises on an unknown name, listing the available ones
        data = None
        if spec.needs_data:
            from bookplace.collect import solved_training_set

            if args.data is None or not (Path(args.data) / "meta.json").is_file():
                raise ValueError(
                    f"--method {args.method} is data-driven: --data must be a dataset train.py generate "
                    f"made (a folder with meta.json), got {args.data}"
                )
            data = solved_training_set(args.data, args.size)
        policy = make_policy(args.method, data=data)
        n = args.n or 100
        ds = export_rollouts(
            args.dataset_id,
            policy_actor(policy),
            range(args.seed_start, args.seed_start + n),
            algorithm_name=f"{args.method}: {spec.label or spec.description} ({spec.solver})",
            data_path=args.data_path,
            overwrite=args.overwrite,
        )
    elif args.data is not None:
        ds = export_dataset(
            args.data,
            args.dataset_id,
            only_success=args.only_success,
            limit=args.n,
            data_path=args.data_path,
            overwrite=args.overwrite,
        )
    else:
        raise ValueError("give --data DIR (stored labels) or --method NAME (roll out a solver)")
    rewards = np.array([ep.rewards[0] for ep in ds.iterate_episodes()])
    from bookshelf_env.env import FAILURE_REWARD

    print(
        f"wrote Minari dataset {args.dataset_id}: {ds.total_episodes} episodes, "
        f"{np.mean(rewards > FAILURE_REWARD):.1%} verified successes"
    )
    return ds


def main(argv: list[str] | None = None) -> int:
    """Run the subcommand ``argv`` names; returns the exit code (2: bad input, one line on stderr)."""
    ns = _parser().parse_args(argv)
    cls = SUBCOMMANDS[ns.command]
    values = dataclass_values(ns, cls)
    try:
        args = cls(**values)
        {"generate": generate, "fit": fit, "export-minari": export_minari}[ns.command](args)
    # bad settings or paths, or a missing optional extra (Ray, Minari): a message, no traceback
    except (ValueError, OSError, ImportError, WorkerError) as e:
        print(f"train.py {ns.command}: {e}", file=sys.stderr)
        return 2
    return 0
