"""Export solver rollouts as a Minari dataset, for offline-RL and imitation libraries.

Each BookPlace episode is one step, so a Minari episode holds two observations (Θ at reset and Θ
after the step, the same vector), one action (the placement, scaled to [-1, 1] as the env reads
it), one reward, ``terminations=[True]`` and the reset seed. Success is in the reward: a placement
the verifier accepts earns ``-disturbance ≥ -1``, a failed one ``FAILURE_REWARD = -2``.

The verdict and what the solver said are in ``infos`` (two entries per key, as the observations:
the reset's, then the step's; the reset entry is False, NaN, "", 0 or -1, and the seed):

* ``success`` (bool): the verifier accepted the placement;
* ``cost`` (float, px²): the stored books' squared displacement, the verdict's ``cost`` (NaN for a
  non-finite action, which is not judged);
* ``objective`` (float, px²): the verdict's model objective (constant dropped), as results.jsonl's;
* ``violations`` (bytes, UTF-8): the verdict's violations, e.g. ``b"overlap[0, 3]=2.1;
  not_on_floor[3]=5"``, empty on success;
* ``violation_amount`` (a dict of float per kind in :data:`VIOLATION_KINDS`): each kind's
  summed amount (px, rad, cos θ or falls, as ``bookshelf_env.Violation``), 0 where absent;
* ``solver_claimed`` (bool), ``solver_status`` (bytes, UTF-8), ``solver_objective`` (float, px²),
  ``solve_time_s`` (float, s, the query's wall clock) and ``fallback_stage`` (int: 0 a candidate
  answered, k > 0 the k-th last-resort stage, -1 not recorded): the solver's side
  (:class:`SolveInfo`; NaN, "" and -1 for an actor that is not a solver);
* ``seed`` (int): the episode's reset seed, also in Minari's own episode metadata
  (``dataset.storage.get_episode_metadata([i])``'s ``seed``, what :func:`episode_seeds` reads).

:func:`episode_verdicts` reads them back as plain Python values. The dataset's metadata strings
(``algorithm_name``, ``description``, ``code_permalink``: the package version and commit) are
strings; ``author`` is ``{"bookplace"}``, because Minari's schema keeps authors as a set (it
asserts so on update and turns the stored list into a set on load).

Two sources:

* :func:`export_dataset`: the stored labels of a ``train.py generate`` directory, replayed in the
  env without solving again. The env rebuilds each instance from its seed, and the export checks
  that its Θ equals the stored one.
* :func:`export_rollouts`: any actor ``act(obs, instance) -> action`` or ``-> (action, SolveInfo)``,
  e.g. a ``SolverPolicy`` through :func:`policy_actor`, run on the seeds given.

Minari is optional: ``pip install 'bookplace[minari]'``. Its ``[create]`` extra (JAX) is not
needed. Datasets go to ``data_path`` (default: Minari's own, ``$MINARI_DATASETS_PATH`` or
``~/.minari/datasets``).
"""

from __future__ import annotations

import contextlib
import math
import os
import subprocess
import warnings
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

# (Θ as observed, Instance) -> action, or (action, SolveInfo)
Actor = Callable[[np.ndarray, Any], "np.ndarray | tuple[np.ndarray, SolveInfo]"]


@dataclass(frozen=True)
class SolveInfo:
    """What the solver said about an episode's action (the infos' solver side)."""

    claimed: bool = False  # the solver's own claim of success (SolveResult.found)
    status: str = ""  # its status text
    objective: float = math.nan  # px², the solver's model objective (NaN: none)
    solve_time_s: float = math.nan  # s, the query's wall clock
    fallback_stage: int = -1  # 0: a candidate answered; k > 0: the k-th last-resort stage; -1: not recorded

    def __post_init__(self) -> None:
        if not isinstance(self.status, str):
            raise ValueError(f"SolveInfo.status must be a str, got {self.status!r}")
        if not isinstance(self.fallback_stage, int) or self.fallback_stage < -1:
            raise ValueError(f"SolveInfo.fallback_stage must be an int >= -1, got {self.fallback_stage!r}")

    @classmethod
    def of(cls, result: Any) -> SolveInfo:
        """From a ``solvers.result.SolveResult``."""
        return cls(
            claimed=bool(result.found),
            status=str(result.status),
            objective=math.nan if result.objective is None else float(result.objective),
            solve_time_s=float(result.wall_time),
            fallback_stage=int(result.extras.get("fallback_stage", 0)),
        )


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


def step_infos(
    info: dict[str, Any], verdict: Any = None, solve: SolveInfo | None = None, seed: int = -1
) -> dict[str, Any]:
    """An episode's ``infos`` from the env's step ``info``, its verdict (``env.unwrapped.last_verdict``;
    None for a non-finite action), what the solver said (``solve``; None: not a solver) and the reset
    ``seed``: the reset entry, then the step's."""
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
    solve = solve or SolveInfo()
    return {
        "success": np.array([False, bool(info.get("success", False))]),
        "cost": np.array([np.nan, np.nan if verdict is None else float(verdict.cost)]),
        "objective": np.array([np.nan, np.nan if verdict is None else float(verdict.objective)]),
        "violations": ["", text],  # a list of str: Minari stores it as UTF-8 strings
        "violation_amount": {k: np.array([0.0, a]) for k, a in amounts.items()},
        "solver_claimed": np.array([False, solve.claimed]),
        "solver_status": ["", solve.status],
        "solver_objective": np.array([np.nan, solve.objective]),
        "solve_time_s": np.array([np.nan, solve.solve_time_s]),
        "fallback_stage": np.array([-1, solve.fallback_stage], dtype=np.int64),
        "seed": np.array([seed, seed], dtype=np.int64),
    }


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def episode_verdicts(dataset: Any) -> list[dict[str, Any]]:
    """Per episode of a ``MinariDataset``, the step's entry of every ``infos`` key as plain values:
    ``success``, ``cost``, ``objective``, ``violations`` (str), ``violation_amount`` ({kind: float}),
    ``solver_claimed``, ``solver_status`` (str), ``solver_objective``, ``solve_time_s``,
    ``fallback_stage`` and ``seed`` (None for a key an older export did not write).

    Raises:
        ValueError: an episode has no verdict in its infos (exported before infos carried one).
    """
    floats = ("cost", "objective", "solver_objective", "solve_time_s")
    out = []
    for ep in dataset.iterate_episodes():
        infos = ep.infos or {}
        if "success" not in infos:
            raise ValueError(
                f"episode {ep.id} has no verdict in its infos (keys {sorted(infos)}): export it again"
            )
        got: dict[str, Any] = {k: float(infos[k][-1]) if k in infos else None for k in floats}
        for key, kind in (
            ("success", bool),
            ("solver_claimed", bool),
            ("fallback_stage", int),
            ("seed", int),
        ):
            got[key] = kind(infos[key][-1]) if key in infos else None
        for key in ("violations", "solver_status"):
            got[key] = _text(infos[key][-1]) if key in infos else None
        got["violation_amount"] = {k: float(v[-1]) for k, v in infos["violation_amount"].items()}
        out.append(got)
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
    evaluate.py method's solver; the infos then carry its claim, status, objective, time and
    fallback stage) or with an SB3-style ``predict(obs)``."""
    from solvers.result import result_action

    if callable(getattr(policy, "solve", None)):

        def act(obs: np.ndarray, instance: Any) -> tuple[np.ndarray, SolveInfo]:
            result = policy.solve(instance)
            return result_action(result, instance), SolveInfo.of(result)

        return act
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
                answer = act(obs, env.unwrapped.instance)
                solve = None
                if isinstance(answer, tuple):
                    answer, solve = answer
                action = np.asarray(answer, dtype=np.float32)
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
                        infos=step_infos(info, env.unwrapped.last_verdict, solve, seed),
                    )
                )
            if exists:  # only now, so a rollout that fails midway leaves the old dataset in place
                minari.delete_dataset(dataset_id)
            with warnings.catch_warnings():  # Minari nags about an author e-mail
                warnings.filterwarnings("ignore", message=r"`author_email` is set")
                return minari.create_dataset_from_buffers(
                    dataset_id=dataset_id,
                    buffer=buffers,
                    env=env,
                    eval_env=env.spec,
                    algorithm_name=name,
                    description=description,
                    author="bookplace",  # Minari stores authors as a set: {"bookplace"}
                    code_permalink=code_version(),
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
    the rows the verifier accepted when labelled; ``limit`` keeps the first rows by seed. How many
    were dropped and why (:func:`select_rows`) is printed (with ``progress``) and ends the
    dataset's description. The infos' solver side is the label's: its claim, status, objective and
    solve time (its fallback stage is not stored: -1).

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
    rows, dropped = select_rows(data, only_success, limit)
    message = drop_message(len(data), dropped)
    if progress:
        print(f"export {directory}: {message}")
    if len(rows) == 0:
        raise ValueError(f"{directory} has no rows to export: {message}")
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
        solve = SolveInfo(
            claimed=bool(data["found"][i]),
            status=str(data["status"][i]),
            objective=float(data["objective"][i]),
            solve_time_s=float(data["solve_time"][i]),
        )  # a label's fallback stage is not stored: -1
        return placement_to_action(data["placement"][i], shelf), solve

    return export_rollouts(
        dataset_id,
        act,
        data["seed"][rows],
        n_books=spec["n_books"],
        algorithm_name=f"{spec['label']} labels ({Path(directory).name})",
        description=(
            f"BookPlace-v0 N={spec['n_books']}: {len(rows)} {spec['label'].upper()} solutions from "
            f"{directory}, one step per episode; reward -disturbance on success, -2 on failure; "
            f"{message}"
        ),
        data_path=data_path,
        overwrite=overwrite,
        progress=progress,
    )


def select_rows(data: Any, only_success: bool = False, limit: int | None = None) -> tuple[np.ndarray, dict]:
    """The rows of a ``learners.dataset.Dataset`` to export, and how many were dropped for each
    reason: ``no placement`` (the solver returned nothing), ``not verified`` (``only_success``),
    ``beyond the limit`` (``limit``)."""
    placed = np.all(np.isfinite(data["placement"].reshape(len(data), -1)), axis=1)
    keep = placed & (data["success"].astype(bool) if only_success else True)
    rows = np.flatnonzero(keep)
    dropped = {
        "no placement (the solver returned nothing)": int((~placed).sum()),
        "not verified (only_success)": int((placed & ~keep).sum()),
        "beyond the limit": max(0, len(rows) - limit) if limit is not None else 0,
    }
    return rows[:limit], dropped


def drop_message(total: int, dropped: dict[str, int]) -> str:
    """``"170 of 200 rows exported; dropped 30: 30 no placement (...)"``."""
    gone = sum(dropped.values())
    why = ", ".join(f"{n} {reason}" for reason, n in dropped.items() if n)
    return f"{total - gone} of {total} rows exported" + (f"; dropped {gone}: {why}" if gone else "")


def code_version() -> str:
    """The package's version and, in a git checkout, its commit: the datasets' ``code_permalink``."""
    from importlib import metadata

    try:
        version = metadata.version("bookplace")
    except metadata.PackageNotFoundError:
        version = "unknown"
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=False,
            cwd=Path(__file__).parent,
        ).stdout.strip()
    except OSError:
        commit = ""
    return f"bookplace {version}" + (f", commit {commit}" if commit else "")


def load_dataset(dataset_id: str, data_path: str | Path | None = None) -> Any:
    """``minari.load_dataset`` under ``data_path``."""
    minari = _minari()
    with _datasets_path(data_path):
        return minari.load_dataset(dataset_id)


def episode_seeds(dataset: Any) -> np.ndarray:
    """The reset seed of every episode of a ``MinariDataset``, in episode order."""
    meta = dataset.storage.get_episode_metadata(dataset.episode_indices)
    return np.array([int(m["seed"]) for m in meta], dtype=np.int64)
