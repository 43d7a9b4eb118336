"""What an evaluation sweep runs: :class:`EvalConfig`, one frozen dataclass whose fields are the flags of
``evaluate.py`` (``--field-name``; :mod:`bookplace.commands.flags` maps them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bookplace.policies.registry import available_policies, policy_spec
from bookshelf_env import TEST_SEED_OFFSET, TOLERANCE_PRESETS, GeneratorConfig
from bookshelf_env.distributions import test_distribution
from learners.files import check_output_folder
from solvers.model import MODEL_PROFILES

BACKENDS = ("process", "ray")  # where the sweep's solves run; the records are the same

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


@dataclass(frozen=True)
class EvalConfig:
    """An evaluation sweep: methods × data sizes × seeded test instances (each field is a flag of
    ``evaluate.py``, ``--field-name``)."""

    out: Path = field(default=Path("runs/eval"), metadata={"help": "output folder (results.jsonl resumes)"})
    methods: tuple[str, ...] = field(
        default=(),
        metadata={
            "help": "policy ids (see bookplace.available_policies()), or all; evaluate.py without it "
            "prints what every method would cost and exits 2 (EvalConfig's empty: all)"
        },
    )
    sizes: tuple[int, ...] = field(
        default=(100, 500, 1000),
        metadata={"help": "training sizes (solved instances) of data-driven methods"},
    )
    n_test: int = field(default=400, metadata={"help": "test instances"})
    n_books: int = field(default=3, metadata={"help": "stored books N (the shelf is derived from it)"})
    seed: int = field(default=0, metadata={"help": "test seeds are TEST_SEED_OFFSET + seed + i"})
    test_distribution: tuple[str, ...] = field(
        default=("paper",),
        metadata={
            "help": "test distribution(s), bookshelf_env.distributions presets (paper, wide, tall, narrow, "
            "tilted): each drawn from the same test seeds; several run one after the other into "
            "--out/<name> and add shift.md and shift.png, every method against the shift. Training "
            "data stay the paper's. Records carry the distribution; it is part of their identity"
        },
    )
    theta_file: Path | None = field(
        default=None, metadata={"help": "evaluate on Θ rows of a .npy/.json/.csv file instead"}
    )
    data_dir: Path = field(
        default=Path("runs/data"), metadata={"help": "cache of training data and learners"}
    )
    jobs: int = field(
        default=1,
        metadata={"help": "worker processes (--backend ray without --ray-address: the private Ray's CPUs)"},
    )
    backend: str = field(
        default="process",
        metadata={
            "help": "process (worker processes on this machine) or ray (Ray tasks: a private Ray of --jobs "
            "CPUs, or the cluster --ray-address names; needs the cluster extra). Same records either way"
        },
    )
    ray_address: str | None = field(
        default=None,
        metadata={"help": "with --backend ray: auto or host:port joins a running cluster (ray start)"},
    )
    quick: bool = field(
        default=False, metadata={"help": "20 instances, 100 training instances, the quick methods"}
    )
    fidelity: bool = field(
        default=False,
        metadata={
            "help": "the fidelity run: every Table I row of the paper, its variants and our departures "
            "(bookplace.policies.paper.FIDELITY_ROWS) at --sizes; fidelity.md compares them"
        },
    )
    readme: Path | None = field(
        default=None,
        metadata={"help": "also write the fidelity table between this file's results markers (README.md)"},
    )
    pictures: int = field(default=3, metadata={"help": "solved shelves drawn per method"})
    mpcc_strategy: str = field(
        default="",
        metadata={
            "help": "MPCC strategy of every MPCC method (bookplace.policies.mpcc_strategies.MPCC_STRATEGIES: "
            "ipopt, uno, uno_then_ipopt, ...); empty: each method's default (the paper's rows: ipopt). "
            "Records carry it, and it is part of a record's identity: a rerun with another strategy "
            "computes anew"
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
        for flag, folder in (("--out", self.out), ("--data-dir", self.data_dir)):
            check_output_folder(folder, flag)
        known = available_policies()
        unknown = [m for m in self.methods if m not in known]
        if unknown:
            raise ValueError(f"unknown method(s) {unknown}; available: {known}")
        for flag, value in (("--n-test", self.n_test), ("--jobs", self.jobs)):
            if value < 1:
                raise ValueError(f"{flag} must be >= 1, got {value}")
        if self.backend not in BACKENDS:
            raise ValueError(f"--backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.ray_address is not None and not self.ray_address:
            raise ValueError("--ray-address must name a cluster (auto or host:port), got an empty string")
        if self.ray_address is not None and self.backend != "ray":
            raise ValueError(f"--ray-address {self.ray_address} needs --backend ray, got {self.backend!r}")
        if self.pictures < 0:
            raise ValueError(f"--pictures must be >= 0, got {self.pictures}")
        try:
            GeneratorConfig(n_books=self.n_books)
        except ValueError as e:
            raise ValueError(f"--n-books {self.n_books} is refused by the generator: {e}") from None
        if not self.test_distribution or len(set(self.test_distribution)) != len(self.test_distribution):
            raise ValueError(
                f"--test-distribution needs one or more distinct names, got {list(self.test_distribution)}"
            )
        for name in self.test_distribution:
            try:
                test_distribution(name).config(self.n_books)
            except ValueError as e:
                raise ValueError(f"--test-distribution: {e}") from None
        if self.readme is not None and self.test_distribution != ("paper",):
            raise ValueError(
                "--readme takes the paper's Table I, so the paper's distribution alone; got "
                f"--test-distribution {list(self.test_distribution)}"
            )
        if self.theta_file is not None and self.test_distribution != ("paper",):
            raise ValueError(
                f"--theta-file gives the instances itself; it takes no --test-distribution, got "
                f"{list(self.test_distribution)}"
            )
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
            from bookplace.policies.mpcc_strategies import check_strategy

            try:
                check_strategy(self.mpcc_strategy)
            except ValueError as e:
                raise ValueError(f"--mpcc-strategy: {e}") from None

    @property
    def distribution(self) -> str:
        """The one test distribution of a single-distribution run (several run one by one)."""
        if len(self.test_distribution) != 1:
            raise ValueError(
                f"a run of several test distributions {self.test_distribution} has no single one: "
                "bookplace.evaluation.evaluate runs them one by one"
            )
        return self.test_distribution[0]
