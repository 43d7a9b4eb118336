"""What every warm-start learner is: fit on solved instances, propose ranked candidates for a Θ.

MIPLearn's split: a learner predicts (``propose``); what is done with a candidate (warm-start an
NLP, fix the binaries of a QP) belongs to the solver and ``SolverPolicy``.

A training set is anything with the arrays ``theta`` (n, 5N+2) and, per the learner's target,
``x`` (n, d) continuous solutions or ``binaries`` (n, b) binary vectors, as attributes or as
``data["theta"]`` columns; row i of each belongs to the same solved instance.
``learners.dataset`` provides one; plain numpy works too (:class:`ArrayData`).

A saved learner (:func:`save_artifact`) is a folder of two files, neither of which can run code
when read (no pickle):

- ``meta.json``: learner name, target, N, training-set size, ``format`` (:data:`ARTIFACT_FORMAT`),
  the learner's settings, its small non-array state (``state``: e.g. the training history) and
  ``arrays_sha256``, the SHA-256 of ``arrays.npz``;
- ``arrays.npz``: every array by name (uncompressed ``np.savez``; network weights as float32
  arrays), read with ``np.load(..., allow_pickle=False)`` after its checksum is checked.

An old (format 1) artifact, ``meta.json`` beside a pickled ``state.pkl``, is refused unread.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from learners.files import check_readable, replacing, write_atomically

ARTIFACT_FORMAT = 2  # bump when a saved learner's layout changes; 1 was meta.json + a pickled state.pkl
META_FILE = "meta.json"
ARRAYS_FILE = "arrays.npz"
LEGACY_FILE = "state.pkl"  # format 1: never read, only recognised and refused

C = TypeVar("C")


class ArtifactError(ValueError):
    """A learner artifact (or training checkpoint) that cannot be used: wrong kind, format or content."""


class LegacyArtifactError(ArtifactError):
    """An artifact in the old pickle format (format 1), refused without being read."""


class ArtifactChecksumError(ArtifactError):
    """``arrays.npz`` does not match the checksum recorded in ``meta.json``."""


@runtime_checkable
class Proposer(Protocol):
    """Θ in, up to k ranked candidates out (best first)."""

    def fit(self, data: Any) -> Proposer: ...

    def propose(self, theta: np.ndarray, k: int) -> list[np.ndarray]: ...


@dataclass(frozen=True)
class ArrayData:
    """A training set from plain arrays."""

    theta: np.ndarray
    x: np.ndarray | None = None
    binaries: np.ndarray | None = None
    lam_x: np.ndarray | None = None  # the MPCC multipliers of x's bounds (primal-dual starts)
    lam_g: np.ndarray | None = None  # ... and of its constraint rows
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ArtifactMeta:
    """What a saved learner was made from (``meta.json``); loading checks it.

    ``settings`` and ``state`` must be JSON-serialisable; ``arrays_sha256`` is filled in by
    :func:`save_artifact`.
    """

    learner: str
    target: str
    n_books: int
    data_size: int
    format: int = ARTIFACT_FORMAT
    settings: dict[str, Any] = field(default_factory=dict)
    state: dict[str, Any] = field(default_factory=dict)  # the non-array state, e.g. training history
    arrays_sha256: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.learner, str) and self.learner):
            raise ValueError(f"ArtifactMeta.learner must be a non-empty str, got {self.learner!r}")
        if self.target not in ("x", "binaries"):
            raise ValueError(f"ArtifactMeta.target must be 'x' or 'binaries', got {self.target!r}")
        for name, low in (("n_books", 1), ("data_size", 0), ("format", 1)):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"ArtifactMeta.{name} must be an int >= {low}, got {value!r}")
        if not (isinstance(self.settings, dict) and isinstance(self.state, dict)):
            raise ValueError("ArtifactMeta.settings and ArtifactMeta.state must be dicts")
        if not isinstance(self.arrays_sha256, str):
            raise ValueError(f"ArtifactMeta.arrays_sha256 must be a str, got {self.arrays_sha256!r}")


def _column(data: Any, name: str) -> Any:
    """``data.name``, or ``data[name]`` for column containers such as ``learners.dataset.Dataset``."""
    value = getattr(data, name, None)
    if value is None:
        try:
            value = data[name]
        except (KeyError, TypeError, IndexError):
            value = None
    return value


def training_arrays(data: Any, target: str) -> tuple[np.ndarray, np.ndarray]:
    """(Θ, targets) from a training set, validated; ``target`` is "x" or "binaries"."""
    if target not in ("x", "binaries"):
        raise ValueError(f"target must be 'x' (continuous solutions) or 'binaries', got {target!r}")
    theta, values = _column(data, "theta"), _column(data, target)
    if theta is None or values is None or np.ndim(theta) != 2:
        raise ValueError(f"training data needs a 2-D 'theta' array and a '{target}' array")
    theta, values = np.asarray(theta, dtype=float), np.asarray(values, dtype=float)
    if len(values) != len(theta) or len(theta) == 0:
        raise ValueError(f"training data has {len(theta)} Θ rows and {len(values)} '{target}' rows")
    for name, arr in (("theta", theta), (target, values)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(
                f"training data's '{name}' holds NaN or inf (row {int(np.argwhere(~np.isfinite(arr))[0][0])})"
            )
    return theta, values


def check_theta(theta: np.ndarray, width: int) -> np.ndarray:
    """One Θ as a float vector of the width the learner was fitted on."""
    try:
        arr = np.asarray(theta, dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError) as e:
        raise ValueError(f"Θ must be a vector of {width} numbers: {e}") from None
    if arr.size != width:
        raise ValueError(f"this learner was fitted on Θ of {width} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("Θ holds NaN or inf")
    return arr


def file_sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB blocks (artifacts and dataset shards)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save_artifact(path: Path, meta: ArtifactMeta, arrays: Mapping[str, np.ndarray]) -> None:
    """Write ``arrays`` to ``arrays.npz`` and ``meta`` (with their checksum) to ``meta.json`` in folder
    ``path``, each atomically; a format-1 ``state.pkl`` left in the folder is removed.

    ``arrays.npz`` is replaced before ``meta.json``: an interruption in between leaves a checksum
    mismatch, which loading reports, never a silently mixed artifact.
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    values = {name: np.asarray(a) for name, a in arrays.items()}
    for name, a in values.items():
        if a.dtype.hasobject:
            raise ValueError(f"artifact array {name!r} holds Python objects; only plain arrays are saved")
    with replacing(path / ARRAYS_FILE) as (f, tmp):  # a file object: np.savez adds no ".npz" to it
        np.savez(f, **values)
        f.flush()
        meta = replace(meta, format=ARTIFACT_FORMAT, arrays_sha256=file_sha256(tmp))
        text = json.dumps(asdict(meta), indent=2)  # before any rename: a non-JSON setting fails here
    write_atomically(path / META_FILE, text)
    (path / LEGACY_FILE).unlink(missing_ok=True)


class ArtifactArrays(dict):
    """The arrays of an artifact by name (``file``: where from); a missing name raises
    :class:`ArtifactError` naming the file."""

    def __init__(self, file: Path, arrays: dict[str, np.ndarray]) -> None:
        super().__init__(arrays)
        self.file = file

    def __missing__(self, name: str) -> np.ndarray:
        raise ArtifactError(f"{self.file} has no array {name!r}: not an artifact this learner wrote")


def _refit_hint(path: Path, learner: str) -> str:
    return (
        f"Recreate it: re-fit (python train.py fit --learner {learner} --data <dataset> --out {path}), "
        "or delete the folder and evaluate.py refits it on its next run"
    )


def load_artifact(
    path: Path, learner: str, n_books: int | None = None
) -> tuple[ArtifactMeta, ArtifactArrays]:
    """Read what :func:`save_artifact` wrote: the meta and the arrays by name.

    Raises:
        FileNotFoundError: no ``meta.json`` in ``path``.
        LegacyArtifactError: a format-1 artifact (pickled ``state.pkl``); it is not read.
        ArtifactChecksumError: ``arrays.npz`` is corrupted, truncated or from another artifact.
        ArtifactError: another learner, format or N, or a malformed file.
    """
    path = Path(path)
    meta_file, arrays_file, legacy = path / META_FILE, path / ARRAYS_FILE, path / LEGACY_FILE
    if legacy.exists():
        raise LegacyArtifactError(
            f"{legacy} is a learner artifact written in an old, unsafe format (format 1: pickle, which "
            f"can run code when read); this version does not read it. {_refit_hint(path, learner)}"
        )
    if not meta_file.exists():
        raise FileNotFoundError(f"no learner artifact in {path} (expected {META_FILE} and {ARRAYS_FILE})")
    try:
        raw = json.loads(meta_file.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise ArtifactError(f"{meta_file} is not valid JSON ({e})") from e
    if not isinstance(raw, dict):
        raise ArtifactError(f"{meta_file} must hold a JSON object, got {type(raw).__name__}")
    if raw.get("format") != ARTIFACT_FORMAT:
        if raw.get("format") == 1:
            raise LegacyArtifactError(
                f"{meta_file} describes a learner artifact in an old, unsafe format (format 1: pickle); "
                f"this version does not read it. {_refit_hint(path, learner)}"
            )
        raise ArtifactError(
            f"{meta_file} has artifact format {raw.get('format')!r}; this version reads {ARTIFACT_FORMAT}. "
            + _refit_hint(path, learner)
        )
    try:
        meta = ArtifactMeta(**raw)
    except (TypeError, ValueError) as e:
        raise ArtifactError(f"{meta_file} is not a valid artifact description: {e}") from e
    if meta.learner != learner:
        raise ArtifactError(f"{path} holds a {meta.learner!r} learner, not {learner!r}")
    if n_books is not None and meta.n_books != n_books:
        raise ArtifactError(f"{path} was fitted for N = {meta.n_books} stored books, not N = {n_books}")
    if not arrays_file.exists():
        raise ArtifactError(f"{arrays_file} is missing: the artifact in {path} is incomplete")
    try:
        check_readable(arrays_file, MAX_ARTIFACT_BYTES, "a learner artifact's arrays")
    except ValueError as e:
        raise ArtifactError(str(e)) from None
    blob = arrays_file.read_bytes()  # hashed and parsed from the same bytes
    if hashlib.sha256(blob).hexdigest() != meta.arrays_sha256:
        raise ArtifactChecksumError(
            f"{arrays_file} does not match the SHA-256 recorded in {meta_file}: it is corrupted, "
            f"truncated or from another artifact. {_refit_hint(path, learner)}"
        )
    try:
        check_unpacked_size(io.BytesIO(blob), MAX_ARTIFACT_BYTES, arrays_file)
        with np.load(io.BytesIO(blob), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except Exception as e:  # numpy raises several types for malformed files; all mean the same here
        raise ArtifactError(f"{arrays_file} is not a readable array file ({e})") from e
    return meta, ArtifactArrays(arrays_file, arrays)


MAX_ARTIFACT_BYTES = 2 << 30  # the paper's CoCo layer at 30 000 rows is 0.76 GiB


def check_unpacked_size(source: Any, limit: int, name: Path) -> None:
    """Refuse an ``.npz`` whose members unpack to more than ``limit`` bytes, before any is unpacked
    (np.savez stores members as they are; a deflated member can claim far more than its file)."""
    if not zipfile.is_zipfile(source):
        return  # not an archive: numpy's own reading refuses it (a .npy, or pickle bytes it will not run)
    with zipfile.ZipFile(source) as z:
        total = sum(info.file_size for info in z.infolist())
    if total > limit:
        raise ValueError(
            f"{name} unpacks to {total / 2**30:.1f} GiB, over the {limit / 2**30:.0f} GiB allowed"
        )


def checked(
    arrays: ArtifactArrays, name: str, shape: tuple[int | None, ...], finite: bool = True
) -> np.ndarray:
    """The array ``name`` of an artifact, checked to have ``shape`` (None: any length there) and, with
    ``finite``, no NaN or inf: a checksum proves the arrays are the ones saved, not that they are sane
    (an artifact edited and its checksum rewritten).

    Raises:
        ArtifactError: the array is missing, misshapen or not finite; the message names it.
    """
    a = np.asarray(arrays[name])
    fits = a.ndim == len(shape) and all(w is None or g == w for g, w in zip(a.shape, shape, strict=True))
    if not fits:
        raise ArtifactError(f"{arrays.file}: array {name!r} has shape {a.shape}, expected {shape}")
    if finite and a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
        raise ArtifactError(f"{arrays.file}: array {name!r} holds NaN or inf")
    return a


def config_from(cls: type[C], settings: Mapping[str, Any], path: Path) -> C:
    """The learner's config dataclass from an artifact's settings, a bad entry naming the file."""
    try:
        return cls(**settings)
    except (TypeError, ValueError) as e:
        raise ArtifactError(f"{Path(path) / META_FILE} holds settings {cls.__name__} refuses: {e}") from e


def smallest_k(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k smallest values, smallest first (ties in index order); a partial sort."""
    if k >= len(values):
        return np.argsort(values, kind="stable")
    part = np.argpartition(values, k - 1)[:k]
    return part[np.argsort(values[part], kind="stable")]
