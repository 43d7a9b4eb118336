"""Export solver rollouts as a Minari dataset, for offline-RL and imitation libraries.

Each BookPlace episode is one step, so a Minari episode holds two observations (Θ at reset and Θ
after the step, the same vector), one action (the placement, scaled to [-1, 1] as the env reads
it), one reward, ``terminations=[True]`` and the reset seed. Success is in the reward: a placement
the verifier accepts earns ``-disturbance ≥ -1``, a failed one ``FAILURE_REWARD = -2``.

The verdict is in ``infos`` (two entries per key, as the observations: the reset's, then the
step's; the reset entry is False, NaN, "" or 0):

* ``success`` (bool): the verifier accepted the placement;
* ``cost`` (float, px²): the stored books' squared displacement, the verdict's ``cost`` (NaN for a
  non-finite action, which is not judged);
* ``violations`` (bytes, UTF-8): the verdict's violations, e.g. ``b"overlap[0, 3]=2.1;
  not_on_floor[3]=5"``, empty on success;
* ``violation_amount`` (a dict of float per kind in :data:`VIOLATION_KINDS`): each kind's
  summed amount (px, rad, cos θ or falls, as ``bookshelf_env.Violation``), 0 where absent.

:func:`episode_verdicts` reads them back as plain Python values.

Two sources:

* :func:`export_dataset`: the stored labels of a ``train.py generate`` directory, replayed in the
  env without solving again. The env rebuilds each instance from its seed, and the export checks
  that its Θ equals the stored one.
* :func:`export_rollouts`: any actor ``act(obs, instance) -> action``, e.g. a ``SolverPolicy``
  through :func:`policy_actor`, run on the seeds given.

Minari is optional: ``pip install 'bookplace[minari]'``. Its ``[create]`` extra (JAX) is not
needed. Datasets go to ``data_path`` (default: Minari's own, ``$MINARI_DATASETS_PATH`` or
``~/.minari/datasets``).
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

Actor = Callable[[np.ndarray, Any], np.ndarray]  # (Θ as observed, Instance) -> action

# the kinds a bookshelf_env.Violation can have (its docstring), one infos["violation_amount"] entry each
VIOLATION_KINDS = (
    "overlap",
    "outside_shelf",
    "not_on_floor",
    "upside_down",
    "moved_by_physics",
    "turned_by_physics",
    "fell_off_floor",
)


def step_infos(info: dict[str, Any], verdict: Any) -> dict[str, Any]:
    """An episode's ``infos`` from the env's step ``info`` and its verdict
    (``env.unwrapped.last_verdict``, None for a non-finite action): the reset entry, then the step's."""
    amounts = dict.fromkeys(VIOLATION_KINDS, 0.0)
    text = ""
    if verdict is not None:
        for v in verdict.violations:
            if v.kind not in amounts:
                raise ValueError(
                    f"unknown violation kind {v.kind!r}; VIOLATION_KINDS lists {VIOLATION_KINDS}"
                )
            amounts[v.kind] += float(v.amount)
        text = "; ".join(str(v) for v in verdict.violations)
    elif info.get("invalid_action", False):
        text = "invalid_action: the action has NaN or infinite entries"
    return {
        "success": np.array([False, bool(info.get("success", False))]),
        "cost": np.array([np.nan, np.nan if verdict is None else float(verdict.cost)]),
        "violations": ["", text],  # a list of str: Minari stores it as UTF-8 strings
        "violation_amount": {k: np.array([0.0, a]) for k, a in amounts.items()},
    }


def episode_verdicts(dataset: Any) -> list[dict[str, Any]]:
    """Per episode of a ``MinariDataset``, the step's verdict from its ``infos``:
    ``{"success": bool, "cost": float, "violations": str, "violation_amount": {kind: float}}``.

    Raises:
        ValueError: an episode has no verdict in its infos (exported before infos carried one).
    """
    out = []
    for ep in dataset.iterate_episodes():
        infos = ep.infos or {}
        if "success" not in infos:
            raise ValueError(
                f"episode {ep.id} has no verdict in its infos (keys {sorted(infos)}): export it again"
            )
        text = infos["violations"][-1]
        out.append(
            {
                "success": bool(infos["success"][-1]),
                "cost": float(infos["cost"][-1]),
                "violations": text.decode() if isinstance(text, bytes) else str(text),
                "violation_amount": {k: float(v[-1]) for k, v in infos["violation_amount"].items()},
            }
        )
    return out


def _minari():
    try:
        import minari
    except ImportError as e:
        raise ImportError(
            "exporting to Minari needs minari with its HDF5 backend: pip install 'bookplace[minari]'"
        ) from e
    return minari


@contextlib.contextmanager
def _datasets_path(data_path: str | Path | None) -> Iterator[None]:
    """Point Minari at ``data_path`` for the duration (it reads an environment variable)."""
    if data_path is None:
        yield
        return
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(data_path).resolve())
    try:
        yield
    finally:
        if old is None:
            del os.environ["MINARI_DATASETS_PATH"]
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def _check_id(dataset_id: str) -> Any:
    """Minari, after checking that ``dataset_id`` is well formed (before any work is done)."""
    minari = _minari()
    from minari.dataset.minari_dataset import parse_dataset_id

    form = f"dataset_id must be (namespace/)name-v<version>, e.g. bookplace/n3-mpcc-v0, got {dataset_id!r}"
    try:
        version = parse_dataset_id(dataset_id)[2]
    except (ValueError, TypeError) as e:  # minari 0.5 raises TypeError for a missing "-v<version>"
        raise ValueError(f"{form} ({e})") from e
    if version is None:
        raise ValueError(form)
    return minari


def policy_actor(policy: Any) -> Actor:
    """An actor from anything with ``solve(instance) -> SolveResult`` (a ``SolverPolicy``, an
    evaluate.py method's solver) or with an SB3-style ``predict(obs)``."""
    from solvers.result import result_action

    if callable(getattr(policy, "solve", None)):
        return lambda obs, instance: result_action(policy.solve(instance), instance)
    if callable(getattr(policy, "predict", None)):
        return lambda obs, instance: policy.predict(obs, deterministic=True)[0]
    raise TypeError(f"policy must have solve(instance) or predict(obs), got {type(policy).__name__}")


def export_rollouts(
    dataset_id: str,
    act: Actor,
    seeds: Iterable[int],
    *,
    n_books: int = 3,
    algorithm_name: str | None = None,
    description: str | None = None,
    data_path: str | Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> Any:
    """Run ``act`` on one ``BookPlace-v0`` episode per seed and store them as a Minari dataset.

    Returns the ``minari.MinariDataset``.

    Raises:
        ImportError: Minari is not installed.
        ValueError: ``dataset_id`` exists already (and ``overwrite`` is False), or no seeds.
    """
    import gymnasium as gym
    from tqdm import tqdm

    from bookshelf_env.env import FAILURE_REWARD  # importing bookshelf_env registers BookPlace-v0

    minari = _check_id(dataset_id)
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("export_rollouts needs at least one seed")
    name = algorithm_name or getattr(act, "__name__", type(act).__name__)
    description = description or (
        f"BookPlace-v0 N={n_books}: {len(seeds)} one-step episodes of {name}; reward -disturbance "
        f"on a verified placement, {FAILURE_REWARD} on a failed one"
    )
    with _datasets_path(data_path):
        exists = minari.storage.get_dataset_path(dataset_id).exists()
        if exists and not overwrite:
            raise ValueError(
                f"a Minari dataset {dataset_id!r} exists already under "
                f"{minari.storage.get_dataset_path()}; pass overwrite=True (--overwrite) or choose another id"
            )
        from minari.data_collector import EpisodeBuffer

        env = gym.make("BookPlace-v0", n_books=n_books)
        buffers = []
        try:
            bar = tqdm(seeds, desc=f"export {dataset_id}", unit="ep", disable=not progress)
            for i, seed in enumerate(bar):
                obs, _ = env.reset(seed=seed)
                action = np.asarray(act(obs, env.unwrapped.instance), dtype=np.float32)
                last, reward, terminated, truncated, info = env.step(action)
                buffers.append(
                    EpisodeBuffer(  # built directly: DataCollector's step recorder needs JAX
                        id=i,
                        seed=seed,
                        observations=np.stack([obs, last]),
                        actions=action[None, :],
                        rewards=np.array([reward]),
                        terminations=np.array([terminated]),
                        truncations=np.array([truncated]),
                        infos=step_infos(info, env.unwrapped.last_verdict),
                    )
                )
            if exists:  # only now, so a rollout that fails midway leaves the old dataset in place
                minari.delete_dataset(dataset_id)
            with warnings.catch_warnings():  # Minari nags about an author e-mail and permalink
                warnings.filterwarnings("ignore", message=r"`(code_permalink|author_email)` is set")
                return minari.create_dataset_from_buffers(
                    dataset_id=dataset_id,
                    buffer=buffers,
                    env=env,
                    eval_env=env.spec,
                    algorithm_name=name,
                    description=description,
                    author="bookplace",
                    data_format="hdf5",
                )
        finally:
            env.close()


def export_dataset(
    directory: str | Path,
    dataset_id: str,
    *,
    only_success: bool = False,
    limit: int | None = None,
    data_path: str | Path | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> Any:
    """Replay the stored solver placements of a ``train.py generate`` directory into Minari.

    Rows without a placement (the solver returned nothing) are skipped; ``only_success`` keeps only
    the rows the verifier accepted when labelled; ``limit`` keeps the first rows by seed.

    The env reads float32 actions, so a stored placement is replayed to within ~3e-6 px or rad. A
    placement that sits exactly on a verifier limit can be judged differently after that rounding:
    5 of the first 1000 rows of the 8500-row N = 3 dataset (4 lying books at the upright limit, one
    chaotic physics case); the episode's reward is the replay's verdict.

    Raises:
        ValueError: the env's instance for a seed does not match the stored Θ (the dataset was
            made with another generator), or nothing is left to export.
    """
    from bookshelf_env import shelf_for
    from bookshelf_env.env import placement_to_action
    from learners.dataset import load

    _check_id(dataset_id)
    data = load(directory, allow_partial=True)
    keep = np.all(np.isfinite(data["placement"].reshape(len(data), -1)), axis=1)
    if only_success:
        keep &= data["success"].astype(bool)
    rows = np.flatnonzero(keep)[:limit]
    if len(rows) == 0:
        raise ValueError(f"{directory} has no rows to export (only_success={only_success})")
    spec = data.meta["spec"]
    shelf = shelf_for(spec["n_books"])  # the env's shelf for this N: actions are scaled by it
    order = iter(rows)  # export_rollouts plays the seeds in this order

    def act(obs: np.ndarray, instance: Any) -> np.ndarray:
        i = next(order)
        if not np.allclose(instance.theta, data["theta"][i], atol=1e-6):
            raise ValueError(
                f"seed {int(data['seed'][i])}: the env's instance has Θ {instance.theta.tolist()}, the "
                f"dataset stored {data['theta'][i].tolist()}: was {directory} made with another generator?"
            )
        return placement_to_action(data["placement"][i], shelf)

    return export_rollouts(
        dataset_id,
        act,
        data["seed"][rows],
        n_books=spec["n_books"],
        algorithm_name=f"{spec['label']} labels ({Path(directory).name})",
        description=(
            f"BookPlace-v0 N={spec['n_books']}: {len(rows)} {spec['label'].upper()} solutions from "
            f"{directory}, one step per episode; reward -disturbance on success, -2 on failure"
        ),
        data_path=data_path,
        overwrite=overwrite,
        progress=progress,
    )


def load_dataset(dataset_id: str, data_path: str | Path | None = None) -> Any:
    """``minari.load_dataset`` under ``data_path``."""
    minari = _minari()
    with _datasets_path(data_path):
        return minari.load_dataset(dataset_id)


def episode_seeds(dataset: Any) -> np.ndarray:
    """The reset seed of every episode of a ``MinariDataset``, in episode order."""
    meta = dataset.storage.get_episode_metadata(dataset.episode_indices)
    return np.array([int(m["seed"]) for m in meta], dtype=np.int64)
