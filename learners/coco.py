"""CoCo (Cauligi et al.): every distinct binary vector is a strategy class; an MLP ranks them.

Training (formulation.md §8): Θ, standardised by the training set's mean and std, goes through a
feed-forward net 5N+2 → hidden (ReLU, dropout) → n_strategies, trained with cross-entropy and
Adam. Defaults are the CoCo code's: one hidden layer of 10 000 units, dropout 0.15, lr 3e-4,
weight decay 1e-5, batch 20, up to 50 epochs. A held-out split (10 %) picks the epoch with the
best validation loss (early stopping, patience 10). Seeded; CPU. Online, ``propose`` returns the
binary vectors of the top-k classes. Inference is a plain numpy forward pass on float32 copies of
the weights (a single query is too small for torch's dispatch to pay off).

What a class proposes (``propose_from``): ``"first"``, its first training vector (the CoCo code's);
``"nearest"``, the class's own training rows nearest the query in standardised Θ (``per_class``
distinct ones per class, class by class in score order), a class-conditional nearest neighbour:
the classifier picks the strategy it can learn (e.g. the 18 mode bits, 26–70 classes), the
nearest rows of that class supply the bits the class does not fix (θ and a sections). The
proposal settings do not change the network: they are not part of a checkpoint's fingerprint.

The paper's 10 000-unit layer makes inference cost ≈ 10 000 × (n_strategies + 17) multiply-adds:
with thousands of strategies that is several ms on one core. ``hidden=1000`` (evaluate.py's
``coco_miqp_small``) is the named faster option, measured side by side in BENCHMARKS.md.

torch is imported lazily: install the ``learn`` extra (``pip install -e '.[learn]'``).
"""

from __future__ import annotations

import copy
import pickle
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bookshelf_env.geometry import n_books_from_theta
from learners.base import (
    ArtifactError,
    ArtifactMeta,
    check_theta,
    config_from,
    load_artifact,
    save_artifact,
    smallest_k,
    training_arrays,
)
from learners.files import replacing

STRATEGIES = ("all", "modes_theta_a", "modes")
PROPOSE_FROM = ("first", "nearest")
PROPOSAL_FIELDS = frozenset(("propose_from", "per_class", "distinct_by", "keep_x"))  # not training settings


def strategy_width(strategy: str, n_books: int, n_bits: int) -> int:
    """How many leading bits of the binary vector (solvers.relaxation layout) make a class."""
    if strategy == "all":
        return n_bits
    from solvers.model import BookshelfModel
    from solvers.relaxation import BinaryLayout

    layout = BinaryLayout(BookshelfModel(n_books))
    if layout.n_bits != n_bits:
        raise ValueError(f"binary vectors of {n_bits} bits do not match the default grid's {layout.n_bits}")
    if strategy == "modes":
        return layout.n_z
    return next(g.offset for g in layout.groups if g.name.startswith("v."))


def _torch():
    try:
        import torch
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("CoCo needs torch: pip install -e '.[learn]'") from e
    return torch


@dataclass(frozen=True)
class CoCoConfig:
    """Training settings; the defaults are the CoCo code's (formulation.md §8)."""

    hidden: int = 10_000  # units of the single hidden layer
    dropout: float = 0.15
    lr: float = 3e-4
    weight_decay: float = 1e-5
    batch_size: int = 20
    epochs: int = 50  # upper bound; early stopping may end sooner
    val_fraction: float = 0.1  # held out for early stopping (0: train on everything, no stopping)
    patience: int = 10  # epochs without a better validation loss before stopping
    seed: int = 0
    threads: int = 2  # torch intra-op threads
    # what a class is: "all" bits (the paper's: every distinct 130-vector), "modes_theta_a" (the
    # modes and the θ and a sections, 66 bits for N = 3: what a pinned QP with free vertex cells
    # reads) or "modes" (18 bits). A class proposes the first training vector that has it.
    strategy: str = "all"
    # what a class proposes: "first" (its first training vector, the CoCo code's) or "nearest" (its
    # training rows nearest the query in standardised Θ, per_class of them, class by class); members
    # count as distinct when they differ in the bits of the distinct_by grouping (a STRATEGIES name:
    # "modes_theta_a" counts rows that differ only in the vertex cells once)
    propose_from: str = "first"
    per_class: int = 1
    distinct_by: str = "all"
    # "nearest" only: also keep every training row's continuous solution x (``member_x_``), for a
    # policy that re-solves from the proposed members' stored solutions as well as from their bits
    keep_x: bool = False

    def __post_init__(self) -> None:
        if self.strategy not in STRATEGIES:
            raise ValueError(f"CoCoConfig.strategy must be one of {STRATEGIES}, got {self.strategy!r}")
        if self.propose_from not in PROPOSE_FROM:
            raise ValueError(
                f"CoCoConfig.propose_from must be one of {PROPOSE_FROM}, got {self.propose_from!r}"
            )
        if self.distinct_by not in STRATEGIES:
            raise ValueError(f"CoCoConfig.distinct_by must be one of {STRATEGIES}, got {self.distinct_by!r}")
        if self.keep_x and self.propose_from != "nearest":
            raise ValueError(
                "CoCoConfig.keep_x needs propose_from='nearest' (the stored x belong to members)"
            )
        for name in ("hidden", "batch_size", "epochs", "patience", "threads", "per_class"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"CoCoConfig.{name} must be an int >= 1, got {value!r}")
        if not 0 <= self.dropout < 1:
            raise ValueError(f"CoCoConfig.dropout must be in [0, 1), got {self.dropout!r}")
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"CoCoConfig.val_fraction must be in [0, 1), got {self.val_fraction!r}")
        if not (self.lr > 0 and self.weight_decay >= 0):
            raise ValueError("CoCoConfig.lr must be > 0 and weight_decay >= 0")


def _fingerprint(theta: np.ndarray, labels: np.ndarray, config: CoCoConfig) -> str:
    """What a checkpoint must have been trained on: the data and every setting."""
    import hashlib

    h = hashlib.sha256()
    for a in (np.ascontiguousarray(theta, dtype=np.float64), np.ascontiguousarray(labels, dtype=np.int64)):
        h.update(a.tobytes())
    training = {k: v for k, v in asdict(config).items() if k not in PROPOSAL_FIELDS}
    h.update(repr(sorted(training.items())).encode())
    h.update(b"adam-fused")  # the optimizer kernel: its state is what a checkpoint resumes
    return h.hexdigest()


CHECKPOINT_KEYS = frozenset(
    ("fingerprint", "net", "opt", "gen", "rng", "best_loss", "best_state", "stale", "history", "epoch")
)


def _save_checkpoint(path: str | Path, **state: Any) -> None:
    """The training state to ``path``, atomically: tensors, state dicts, numbers, strings and lists of
    dicts only, what ``torch.load(..., weights_only=True)`` reads back (no arbitrary objects)."""
    torch = _torch()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as (f, _):
        torch.save(state, f)


def _load_checkpoint(path: str | Path) -> dict[str, Any]:
    """A checkpoint written by :func:`_save_checkpoint`, read with ``weights_only=True`` (runs no code).

    Raises:
        ArtifactError: not a checkpoint this code wrote (a pickle payload, a damaged file, other keys).
    """
    torch = _torch()
    hint = "delete it to start the fit afresh"
    try:
        saved = torch.load(path, weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError) as e:
        lines = str(e).splitlines() or [type(e).__name__]
        reason = next((line for line in lines if "Unsupported global" in line), lines[0])
        reason = reason.split(". Please use")[0].strip()  # torch's advice to allowlist: not for crafted files
        raise ArtifactError(
            f"{path} is not a CoCo checkpoint that can be read safely: torch.load(weights_only=True) refused "
            f"it ({reason}); {hint}"
        ) from e
    if not isinstance(saved, dict) or set(saved) != CHECKPOINT_KEYS:
        raise ArtifactError(f"{path} does not hold the entries of a CoCo checkpoint; {hint}")
    return saved


def _network(n_in: int, hidden: int, n_out: int, dropout: float):
    nn = _torch().nn
    return nn.Sequential(nn.Linear(n_in, hidden), nn.ReLU(), nn.Dropout(dropout), nn.Linear(hidden, n_out))


class CoCoProposer:
    """Strategy classifier over binary vectors; ``propose`` gives the top-k strategies."""

    name = "coco"

    def __init__(self, config: CoCoConfig | None = None) -> None:
        self.config = config or CoCoConfig()
        self.strategies_: np.ndarray | None = None  # (n_classes, n_binaries) int8
        self.mean_: np.ndarray | None = None
        self.std_: np.ndarray | None = None
        self.net_ = None
        self.history_: list[dict[str, float]] = []
        self.data_size_ = 0
        # propose_from="nearest": every training row's standardised Θ, class and binary vector
        self.member_features_: np.ndarray | None = None
        self.member_labels_: np.ndarray | None = None
        self.member_bits_: np.ndarray | None = None
        self.member_x_: np.ndarray | None = None  # keep_x: every training row's continuous solution
        self.finished_ = True  # False: a fit ended by its stop_after budget (the best epoch so far)

    def fit(
        self,
        data: Any,
        progress: bool = False,
        checkpoint: str | Path | None = None,
        stop_after: int | None = None,
    ) -> CoCoProposer:
        """Train on ``data``; see the module docstring for the recipe.

        Args:
            checkpoint: a file to save the training state to after every epoch (atomically) and
                to resume from: rerunning an interrupted fit with the same data and settings
                continues where it stopped and ends with the same network as an uninterrupted
                run. A checkpoint made from other data or settings raises ValueError.
            stop_after: end this call after this many epochs (time budgets, tests); with a
                checkpoint, a later call resumes. 0 trains nothing: the network is the
                checkpoint's best epoch (a fit stopped from outside, read back as it stands).
        """
        torch = _torch()
        cfg = self.config
        theta, bits, labels, features = self._prepare(data)
        strategies = self.strategies_

        torch.set_num_threads(cfg.threads)
        gen = torch.Generator().manual_seed(cfg.seed)
        torch.manual_seed(cfg.seed)
        order = np.random.default_rng(cfg.seed).permutation(len(theta))
        n_val = int(round(cfg.val_fraction * len(theta))) if len(theta) >= 10 else 0
        val, train = order[:n_val], order[n_val:]
        x = torch.as_tensor(features, dtype=torch.float32)
        y = torch.as_tensor(labels.reshape(-1), dtype=torch.long)
        net = _network(x.shape[1], cfg.hidden, len(strategies), cfg.dropout)
        # The same Adam; the fused kernel makes CPU steps over the ~10 000 × classes output layer
        # 2.6× faster (BENCHMARKS.md), which is what makes the paper's layer trainable here.
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
        loss_fn = torch.nn.CrossEntropyLoss()
        best_loss, best_state, stale, first = np.inf, None, 0, 0
        self.history_ = []
        fingerprint = _fingerprint(theta, labels, cfg)
        if checkpoint is not None and Path(checkpoint).exists():
            saved = _load_checkpoint(checkpoint)
            if saved["fingerprint"] != fingerprint:
                raise ArtifactError(
                    f"{checkpoint} is a CoCo checkpoint for other data or settings; delete it or "
                    "pass another path"
                )
            net.load_state_dict(saved["net"])
            opt.load_state_dict(saved["opt"])
            gen.set_state(saved["gen"])
            torch.set_rng_state(saved["rng"])
            best_loss, best_state, stale = saved["best_loss"], saved["best_state"], saved["stale"]
            self.history_, first = saved["history"], saved["epoch"] + 1
        finished = bool(self.history_) and (n_val and stale >= cfg.patience)
        epochs = range(first, cfg.epochs) if not finished else range(0)
        if progress:
            from tqdm import tqdm

            epochs = tqdm(epochs, desc="coco epochs", unit="epoch", initial=first, total=cfg.epochs)
        for done, epoch in enumerate(epochs, start=1):
            if stop_after is not None and done > stop_after:
                break
            began = time.perf_counter()
            net.train()
            perm = torch.as_tensor(train)[torch.randperm(len(train), generator=gen)]
            total = 0.0
            for start in range(0, len(perm), cfg.batch_size):
                batch = perm[start : start + cfg.batch_size]
                opt.zero_grad()
                loss = loss_fn(net(x[batch]), y[batch])
                loss.backward()
                opt.step()
                total += loss.item() * len(batch)
            record = {"epoch": epoch, "train_loss": total / max(1, len(train))}
            if n_val:
                net.eval()
                with torch.no_grad():
                    logits = net(x[val])
                    val_loss = float(loss_fn(logits, y[val]))
                    record["val_loss"] = val_loss
                    record["val_top1"] = float((logits.argmax(1) == y[val]).float().mean())
                if val_loss < best_loss - 1e-6:
                    best_loss, best_state, stale = val_loss, copy.deepcopy(net.state_dict()), 0
                else:
                    stale += 1
            record["seconds"] = time.perf_counter() - began  # the epoch's wall clock, validation included
            self.history_.append(record)
            if checkpoint is not None:
                _save_checkpoint(
                    checkpoint,
                    fingerprint=fingerprint,
                    net=net.state_dict(),
                    opt=opt.state_dict(),
                    gen=gen.get_state(),
                    rng=torch.get_rng_state(),
                    best_loss=best_loss,
                    best_state=best_state,
                    stale=stale,
                    history=self.history_,
                    epoch=epoch,
                )
            if n_val and stale >= cfg.patience:
                break
        # done when early stopping ended it or every epoch ran; a stop_after budget leaves it unfinished
        self.finished_ = bool(n_val and stale >= cfg.patience) or len(self.history_) >= cfg.epochs
        if best_state is not None:
            net.load_state_dict(best_state)
        net.eval()
        self.net_ = net
        self._cache_weights()
        return self

    def _prepare(self, data: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Classes, standardisation and (``"nearest"``) members from the training data: sets
        ``strategies_``, ``mean_``, ``std_``, ``data_size_``; returns Θ, bits, labels, features."""
        theta, binaries = training_arrays(data, "binaries")
        bits = np.rint(binaries).astype(np.int8)
        width = strategy_width(self.config.strategy, n_books_from_theta(theta.shape[1]), bits.shape[1])
        _, first, labels = np.unique(bits[:, :width], axis=0, return_index=True, return_inverse=True)
        labels = labels.ravel()
        self.strategies_ = bits[first]  # each class's first training vector (the whole vector, all groups)
        self.data_size_ = len(theta)
        self.mean_ = theta.mean(axis=0)
        std = theta.std(axis=0)
        self.std_ = np.where(std > 1e-9, std, 1.0)
        features = (theta - self.mean_) / self.std_
        self._set_members(
            features, labels, bits, training_arrays(data, "x")[1] if self.config.keep_x else None
        )
        return theta, bits, labels, features

    def with_proposal(self, data: Any, **settings: Any) -> CoCoProposer:
        """The same network with other proposal settings (:data:`PROPOSAL_FIELDS`, which training
        does not read), its members taken from ``data``, which must be the data it was trained on
        (the same classes and standardisation), so the result equals a fit with those settings.

        Raises:
            ValueError: a setting that is not a proposal setting, or other training data.
        """
        self._check_fitted()
        if set(settings) - PROPOSAL_FIELDS:
            raise ValueError(f"with_proposal takes proposal settings only ({sorted(PROPOSAL_FIELDS)})")
        other = CoCoProposer(replace(self.config, **settings))
        other._prepare(data)
        if not (
            other.strategies_.shape == self.strategies_.shape
            and np.array_equal(other.strategies_, self.strategies_)
            and np.array_equal(other.mean_, self.mean_)
            and np.array_equal(other.std_, self.std_)
        ):
            raise ValueError("with_proposal needs the data this CoCo learner was trained on")
        other.net_, other.history_ = self.net_, list(self.history_)
        other._cache_weights()
        return other

    def _set_members(
        self, features: np.ndarray, labels: np.ndarray, bits: np.ndarray, x: np.ndarray | None = None
    ) -> None:
        """Keep the training rows a ``"nearest"`` proposal picks from (nothing for ``"first"``)."""
        if self.config.propose_from != "nearest":
            self.member_features_ = self.member_labels_ = self.member_bits_ = self.member_x_ = None
            return
        self.member_x_ = None if x is None else np.asarray(x, dtype=np.float64)
        self.member_features_ = np.ascontiguousarray(features, dtype=np.float64)
        # ‖m‖² per row: a query's squared distances are then one matrix-vector product
        self._member_sq = np.einsum("ij,ij->i", self.member_features_, self.member_features_)
        self.member_labels_ = np.asarray(labels, dtype=np.int64)
        self.member_bits_ = np.asarray(bits, dtype=np.int8)
        n_books = n_books_from_theta(features.shape[1])
        self._distinct_width = strategy_width(self.config.distinct_by, n_books, self.member_bits_.shape[1])
        order = np.argsort(self.member_labels_, kind="stable")
        bounds = np.searchsorted(self.member_labels_[order], np.arange(len(self.strategies_) + 1))
        self._class_rows = [order[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]

    def _cache_weights(self) -> None:
        first, last = self.net_[0], self.net_[3]
        self._w1 = np.ascontiguousarray(first.weight.detach().numpy().T, dtype=np.float32)
        self._b1 = first.bias.detach().numpy().astype(np.float32)
        self._w2 = np.ascontiguousarray(last.weight.detach().numpy().T, dtype=np.float32)
        self._b2 = last.bias.detach().numpy().astype(np.float32)

    def _check_fitted(self) -> None:
        if self.net_ is None:
            raise RuntimeError("CoCoProposer is not fitted: call fit(data) or CoCoProposer.load(path)")

    def scores(self, theta: np.ndarray) -> np.ndarray:
        """Class logits for one Θ (the network in eval mode: no dropout)."""
        self._check_fitted()
        features = ((check_theta(theta, len(self.mean_)) - self.mean_) / self.std_).astype(np.float32)
        hidden = np.maximum(features @ self._w1 + self._b1, 0.0)
        return hidden @ self._w2 + self._b2

    def propose(self, theta: np.ndarray, k: int) -> list[np.ndarray]:
        """Binary vectors of the k highest-scoring strategies, best first (``propose_from="nearest"``:
        each class's ``per_class`` members nearest Θ, class by class; fewer than k when the classes
        run out of distinct members)."""
        if not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be an int >= 1, got {k!r}")
        if self.config.propose_from == "first":
            return [self.strategies_[i].copy() for i in smallest_k(-self.scores(theta), k)]
        return [self.member_bits_[row].copy() for row in self.propose_rows(theta, k)]

    def propose_rows(self, theta: np.ndarray, k: int) -> list[int]:
        """``propose_from="nearest"``: the training rows whose vectors :meth:`propose` returns, in order
        (their stored solutions are ``member_x_[rows]`` with ``keep_x``)."""
        if self.config.propose_from != "nearest":
            raise ValueError("propose_rows needs CoCoConfig(propose_from='nearest')")
        if not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be an int >= 1, got {k!r}")
        scores = self.scores(theta)
        query = (np.asarray(theta, dtype=float) - self.mean_) / self.std_
        # ‖m − q‖² = ‖m‖² − 2 m·q + ‖q‖²: 8× faster than the differences at 30 000 rows (0.84 → 0.1 ms)
        dist = self._member_sq - 2.0 * (self.member_features_ @ query) + query @ query
        out: list[int] = []
        seen: set[bytes] = set()
        for cls in np.argsort(-scores, kind="stable"):
            taken = 0
            for row in self._nearest_members(cls, dist, seen):
                out.append(int(row))
                taken += 1
                if taken == self.config.per_class or len(out) == k:
                    break
            if len(out) == k:
                break
        return out

    def _nearest_members(self, cls: int, dist: np.ndarray, seen: set[bytes]):
        """Class ``cls``'s rows nearest first (by ``dist``), each new at the distinct_by width (added to
        ``seen`` as it is yielded): a partial sort of the nearest few, the whole class only if needed."""
        rows = self._class_rows[cls]
        visited: set[int] = set()
        few = smallest_k(dist[rows], min(len(rows), 2 * self.config.per_class))
        for window in (few, None):
            for row in rows[window if window is not None else np.argsort(dist[rows], kind="stable")]:
                if row in visited:
                    continue
                visited.add(row)
                key = self.member_bits_[row, : self._distinct_width].tobytes()
                if key not in seen:
                    seen.add(key)
                    yield row

    @property
    def n_strategies(self) -> int:
        self._check_fitted()
        return len(self.strategies_)

    def fit_to(
        self, path: str | Path, data: Any, progress: bool = False, stop_after: int | None = None
    ) -> CoCoProposer:
        """Fit and save the artifact in folder ``path``, checkpointing there as it trains: an
        interrupted call, rerun, resumes. With ``stop_after`` the call ends after that many epochs
        and saves the best epoch so far, marked unfinished in meta.json (``finished_``); the
        checkpoint stays for the next call. It is removed once a finished artifact is saved."""
        checkpoint = Path(path) / "checkpoint.pt"
        self.fit(data, progress=progress, checkpoint=checkpoint, stop_after=stop_after)
        self.save(path)
        if self.finished_:
            checkpoint.unlink(missing_ok=True)
        return self

    def save(self, path: Path) -> None:
        """Strategies, standardisation and the network's weights (``net.<parameter>``) as arrays, the
        training history in meta.json (:func:`save_artifact`)."""
        self._check_fitted()
        meta = ArtifactMeta(
            self.name,
            "binaries",
            n_books_from_theta(len(self.mean_)),
            self.data_size_,
            settings=asdict(self.config),
            state={"history": self.history_, "finished": self.finished_},
        )
        arrays = {"strategies": self.strategies_, "mean": self.mean_, "std": self.std_}
        if self.config.propose_from == "nearest":
            arrays.update(
                member_features=self.member_features_,
                member_labels=self.member_labels_,
                member_bits=self.member_bits_,
            )
            if self.member_x_ is not None:
                arrays["member_x"] = self.member_x_
        arrays.update({f"net.{k}": v.numpy() for k, v in self.net_.state_dict().items()})
        save_artifact(path, meta, arrays)

    @classmethod
    def load(cls, path: Path, n_books: int | None = None) -> CoCoProposer:
        """A proposer saved by :meth:`save`, its torch network rebuilt from the stored arrays."""
        torch = _torch()
        meta, arrays = load_artifact(path, cls.name, n_books)
        proposer = cls(config_from(CoCoConfig, meta.settings, path))
        proposer.strategies_ = arrays["strategies"]
        proposer.mean_, proposer.std_ = arrays["mean"], arrays["std"]
        if proposer.config.propose_from == "nearest":
            members = [arrays[f"member_{name}"] for name in ("features", "labels", "bits")]
            proposer._set_members(*members, arrays["member_x"] if proposer.config.keep_x else None)
        net = _network(
            len(proposer.mean_), proposer.config.hidden, len(proposer.strategies_), proposer.config.dropout
        )
        try:
            net.load_state_dict({k: torch.as_tensor(arrays[f"net.{k}"]) for k in net.state_dict()})
        except RuntimeError as e:  # weights of other shapes than the settings say
            raise ArtifactError(f"{arrays.file} does not match its settings: {e}") from e
        net.eval()
        proposer.net_, proposer.data_size_ = net, meta.data_size
        proposer.history_ = meta.state.get("history", [])
        proposer.finished_ = bool(meta.state.get("finished", True))  # artifacts before the flag were finished
        proposer._cache_weights()
        return proposer
