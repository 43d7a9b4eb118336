"""Behaviour cloning: an MLP regresses the solver's full continuous solution x from Θ.

Inputs and outputs are standardised by the training set; the loss is mean squared error in the
standardised space; Adam; a held-out split (10 %) keeps the epoch with the best validation loss.
``ensemble`` members differ only in their seed. ``propose(theta, k)`` returns, best first, the
ensemble mean and then the members' own predictions (k ≤ ensemble + 1), optionally widened by
Gaussian noise in the standardised space when more candidates are asked for than members exist.

Used two ways: as the MPCC's warm start (a candidate x), and as a direct policy (the placement
read off x, judged by ``verify`` as it stands).

torch is imported lazily: install the ``learn`` extra (``pip install -e '.[learn]'``).
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bookshelf_env.geometry import n_books_from_theta
from learners.base import (
    ArtifactError,
    ArtifactMeta,
    check_theta,
    checked,
    config_from,
    load_artifact,
    save_artifact,
    training_arrays,
)
from learners.coco import _torch


@dataclass(frozen=True)
class BCConfig:
    """Training settings of :class:`BCProposer`."""

    hidden: tuple[int, ...] = (256, 256)  # hidden layer widths (ReLU)
    lr: float = 1e-3
    weight_decay: float = 1e-5
    batch_size: int = 64
    epochs: int = 300  # upper bound; early stopping may end sooner
    val_fraction: float = 0.1
    patience: int = 20
    ensemble: int = 1  # independently seeded members
    noise: float = 0.1  # std of extra candidates around the mean, in standardised units
    seed: int = 0
    threads: int = 2

    def __post_init__(self) -> None:
        if not self.hidden or any((not isinstance(h, int)) or h < 1 for h in self.hidden):
            raise ValueError(f"BCConfig.hidden must be positive ints, got {self.hidden!r}")
        for name in ("batch_size", "epochs", "patience", "ensemble", "threads"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"BCConfig.{name} must be an int >= 1, got {value!r}")
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"BCConfig.val_fraction must be in [0, 1), got {self.val_fraction!r}")
        if not (self.lr > 0 and self.weight_decay >= 0 and self.noise >= 0):
            raise ValueError("BCConfig.lr must be > 0; weight_decay and noise >= 0")


def _mlp(n_in: int, hidden: tuple[int, ...], n_out: int):
    nn = _torch().nn
    layers, width = [], n_in
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    return nn.Sequential(*layers, nn.Linear(width, n_out))


class BCProposer:
    """Θ → x regression; ``propose`` gives continuous warm starts for the MPCC."""

    name = "bc"

    def __init__(self, config: BCConfig | None = None) -> None:
        self.config = config or BCConfig()
        self.nets_: list = []
        self.stats_: dict[str, np.ndarray] = {}
        self.data_size_ = 0
        self.history_: list[list[dict[str, float]]] = []

    def fit(self, data: Any) -> BCProposer:
        torch = _torch()
        cfg = self.config
        theta, x = training_arrays(data, "x")
        n_books_from_theta(theta.shape[1])
        self.data_size_ = len(theta)
        std_t, std_x = theta.std(0), x.std(0)
        self.stats_ = {
            "theta_mean": theta.mean(0), "theta_std": np.where(std_t > 1e-9, std_t, 1.0),
            "x_mean": x.mean(0), "x_std": np.where(std_x > 1e-9, std_x, 1.0),
        }  # fmt: skip
        inputs = torch.as_tensor(
            (theta - self.stats_["theta_mean"]) / self.stats_["theta_std"], dtype=torch.float32
        )
        targets = torch.as_tensor((x - self.stats_["x_mean"]) / self.stats_["x_std"], dtype=torch.float32)
        torch.set_num_threads(cfg.threads)
        order = np.random.default_rng(cfg.seed).permutation(len(theta))
        n_val = int(round(cfg.val_fraction * len(theta))) if len(theta) >= 10 else 0
        val, train = torch.as_tensor(order[:n_val]), torch.as_tensor(order[n_val:])
        self.nets_, self.history_ = [], []
        for member in range(cfg.ensemble):
            torch.manual_seed(cfg.seed + member)
            gen = torch.Generator().manual_seed(cfg.seed + member)
            net = _mlp(inputs.shape[1], cfg.hidden, targets.shape[1])
            opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
            best, best_state, stale, history = np.inf, None, 0, []
            for epoch in range(cfg.epochs):
                net.train()
                perm = train[torch.randperm(len(train), generator=gen)]
                for start in range(0, len(perm), cfg.batch_size):
                    batch = perm[start : start + cfg.batch_size]
                    opt.zero_grad()
                    loss = torch.mean((net(inputs[batch]) - targets[batch]) ** 2)
                    loss.backward()
                    opt.step()
                record = {"epoch": epoch, "train_loss": loss.item()}
                if n_val:
                    net.eval()
                    with torch.no_grad():
                        val_loss = torch.mean((net(inputs[val]) - targets[val]) ** 2).item()
                    record["val_loss"] = val_loss
                    if val_loss < best - 1e-6:
                        best, best_state, stale = val_loss, copy.deepcopy(net.state_dict()), 0
                    else:
                        stale += 1
                history.append(record)
                if n_val and stale >= cfg.patience:
                    break
            if best_state is not None:
                net.load_state_dict(best_state)
            net.eval()
            self.nets_.append(net)
            self.history_.append(history)
        return self

    def _check_fitted(self) -> None:
        if not self.nets_:
            raise RuntimeError("BCProposer is not fitted: call fit(data) or BCProposer.load(path)")

    def predict_standardised(self, theta: np.ndarray) -> np.ndarray:
        """(members, d) predictions in standardised output units."""
        torch = _torch()
        self._check_fitted()
        t = (check_theta(theta, len(self.stats_["theta_mean"])) - self.stats_["theta_mean"]) / self.stats_[
            "theta_std"
        ]
        inp = torch.as_tensor(t, dtype=torch.float32)[None]
        with torch.no_grad():
            return np.stack([net(inp)[0].numpy().astype(float) for net in self.nets_])

    def predict(self, theta: np.ndarray) -> np.ndarray:
        """The ensemble mean of x for one Θ."""
        return self.propose(theta, 1)[0]

    def propose(self, theta: np.ndarray, k: int) -> list[np.ndarray]:
        """k candidate x: the ensemble mean, the members, then seeded noise around the mean."""
        if not isinstance(k, int | np.integer) or k < 1:
            raise ValueError(f"k must be an int >= 1, got {k!r}")
        members = self.predict_standardised(theta)
        cands = [members.mean(0)]
        if len(members) > 1:
            cands += list(members)
        rng = np.random.default_rng(self.config.seed)
        while len(cands) < k:
            cands.append(cands[0] + rng.normal(scale=self.config.noise, size=cands[0].shape))
        return [c * self.stats_["x_std"] + self.stats_["x_mean"] for c in cands[:k]]

    def save(self, path: Path) -> None:
        """Standardisation statistics and every member's weights as arrays (``net<m>.<parameter>``),
        the training history in meta.json (:func:`save_artifact`)."""
        self._check_fitted()
        meta = ArtifactMeta(
            self.name,
            "x",
            n_books_from_theta(len(self.stats_["theta_mean"])),
            self.data_size_,
            settings={**asdict(self.config), "hidden": list(self.config.hidden)},
            state={"history": self.history_},
        )
        arrays = dict(self.stats_)
        for m, net in enumerate(self.nets_):
            arrays.update({f"net{m}.{k}": v.numpy() for k, v in net.state_dict().items()})
        save_artifact(path, meta, arrays)

    @classmethod
    def load(cls, path: Path, n_books: int | None = None) -> BCProposer:
        """A proposer saved by :meth:`save`, its torch members rebuilt from the stored arrays."""
        torch = _torch()
        meta, arrays = load_artifact(path, cls.name, n_books)
        hidden = meta.settings.get("hidden")  # a JSON list; the config holds a tuple
        settings = {**meta.settings, "hidden": tuple(hidden) if isinstance(hidden, list) else hidden}
        proposer = cls(config_from(BCConfig, settings, path))
        width = 5 * meta.n_books + 2
        proposer.stats_ = {k: checked(arrays, k, (width,) if k.startswith("theta") else (None,))
                           for k in ("theta_mean", "theta_std", "x_mean", "x_std")}  # fmt: skip
        if np.any(proposer.stats_["theta_std"] <= 0) or np.any(proposer.stats_["x_std"] <= 0):
            raise ArtifactError(f"{arrays.file}: the scales must be positive")
        for key in (k for k in arrays if k.startswith("net")):
            checked(arrays, key, arrays[key].shape)  # finite weights
        proposer.history_, proposer.data_size_ = meta.state.get("history", []), meta.data_size
        n_in, n_out = len(proposer.stats_["theta_mean"]), len(proposer.stats_["x_mean"])
        for m in range(proposer.config.ensemble):
            net = _mlp(n_in, proposer.config.hidden, n_out)
            names = net.state_dict().keys()
            try:
                net.load_state_dict({k: torch.as_tensor(arrays[f"net{m}.{k}"]) for k in names})
            except RuntimeError as e:  # weights of other shapes than the settings say
                raise ArtifactError(f"{arrays.file} does not match its settings: {e}") from e
            net.eval()
            proposer.nets_.append(net)
        return proposer
