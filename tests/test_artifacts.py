"""Saved learners hold no pickle: round trips, refused old and crafted files, checksums."""

import hashlib
import json
import pathlib
import pickle

import numpy as np
import pytest

from learners.base import (
    ARRAYS_FILE,
    ARTIFACT_FORMAT,
    META_FILE,
    ArrayData,
    ArtifactChecksumError,
    ArtifactError,
    LegacyArtifactError,
)
from learners.knn import KNNConfig, KNNProposer


class _Payload:
    """Unpickling this creates ``marker``: the stand-in for code a crafted file would run."""

    def __init__(self, marker: pathlib.Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def _payload_bytes(marker: pathlib.Path) -> bytes:
    blob = pickle.dumps({"theta": _Payload(marker)})
    live = marker.with_name(marker.name + ".live")
    pickle.loads(pickle.dumps(_Payload(live)))  # the payload does run when unpickled
    assert live.exists()
    return blob


def _toy(n=40, seed=0):
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=(n, 17)) * np.r_[np.tile([50, 30, 1, 20, 10], 3), 20, 10]
    return ArrayData(theta=theta, x=rng.normal(size=(n, 30)), binaries=rng.integers(0, 2, size=(n, 130)))


def _fitted(kind: str, data: ArrayData):
    if kind.startswith("knn"):
        return KNNProposer(KNNConfig(target=kind.split("-")[1])).fit(data)
    pytest.importorskip("torch")
    if kind == "coco":
        from learners.coco import CoCoConfig, CoCoProposer

        return CoCoProposer(CoCoConfig(hidden=8, epochs=2)).fit(data)
    from learners.bc import BCConfig, BCProposer

    return BCProposer(BCConfig(hidden=(8,), epochs=3, ensemble=2)).fit(data)


KINDS = ["knn-x", "knn-binaries", "coco", "bc"]


@pytest.mark.parametrize("kind", KINDS)
def test_each_learner_saves_json_and_npz_and_loads_to_identical_proposals(tmp_path, kind):
    data = _toy()
    learner = _fitted(kind, data)
    learner.save(tmp_path / "a")
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [ARRAYS_FILE, META_FILE]
    meta = json.loads((tmp_path / "a" / META_FILE).read_text())
    assert meta["format"] == ARTIFACT_FORMAT
    assert meta["arrays_sha256"] == hashlib.sha256((tmp_path / "a" / ARRAYS_FILE).read_bytes()).hexdigest()
    with np.load(tmp_path / "a" / ARRAYS_FILE, allow_pickle=False) as npz:
        assert all(npz[name].dtype != object for name in npz.files)
    again = type(learner).load(tmp_path / "a", n_books=3)
    assert again.config == learner.config
    assert getattr(again, "history_", None) == getattr(learner, "history_", None)
    for theta in data.theta[:5] + 0.5:
        for a, b in zip(again.propose(theta, 4), learner.propose(theta, 4), strict=True):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kind", KINDS)
def test_an_old_pickle_artifact_is_refused_unread(tmp_path, kind):
    learner = _fitted(kind, _toy())
    folder, marker = tmp_path / "old", tmp_path / "MARKER"
    folder.mkdir()
    old_meta = {"learner": learner.name, "target": "x", "n_books": 3, "data_size": 40, "format": 1}
    (folder / META_FILE).write_text(json.dumps({**old_meta, "settings": {}}))
    (folder / "state.pkl").write_bytes(_payload_bytes(marker))
    with pytest.raises(LegacyArtifactError, match=r"state\.pkl.*old, unsafe format.*train\.py fit") as err:
        type(learner).load(folder, n_books=3)
    assert "delete the folder" in str(err.value)
    assert not marker.exists()


def test_the_registry_refuses_an_old_cached_artifact_and_a_save_replaces_it(tmp_path):
    from bookplace.policies.registry import fitted_learner

    folder, marker = tmp_path / "cache", tmp_path / "MARKER"
    folder.mkdir()
    (folder / META_FILE).write_text(json.dumps({"learner": "knn", "format": 1}))
    (folder / "state.pkl").write_bytes(_payload_bytes(marker))
    with pytest.raises(ArtifactError, match="old, unsafe format"):
        fitted_learner("knn_mpcc", None, folder)
    assert not marker.exists()
    knn = KNNProposer().fit(_toy())
    knn.save(folder)  # re-fitting into the folder removes the old state.pkl
    assert not (folder / "state.pkl").exists()
    assert fitted_learner("knn_mpcc", None, folder).data_size == knn.data_size


def test_pickle_bytes_written_over_the_arrays_file_run_nothing(tmp_path):
    KNNProposer().fit(_toy()).save(tmp_path / "a")
    arrays, marker = tmp_path / "a" / ARRAYS_FILE, tmp_path / "MARKER"
    arrays.write_bytes(_payload_bytes(marker))
    with pytest.raises(ArtifactChecksumError, match=r"arrays\.npz does not match the SHA-256"):
        KNNProposer.load(tmp_path / "a")
    # with meta.json rewritten to match too, numpy still refuses to unpickle
    meta_file = tmp_path / "a" / META_FILE
    meta = json.loads(meta_file.read_text())
    meta["arrays_sha256"] = hashlib.sha256(arrays.read_bytes()).hexdigest()
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(ArtifactError, match=r"arrays\.npz is not a readable array file.*allow_pickle"):
        KNNProposer.load(tmp_path / "a")
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["bit flip", "truncated", "swapped"])
def test_a_damaged_arrays_file_fails_its_checksum(tmp_path, damage):
    data = _toy()
    KNNProposer().fit(data).save(tmp_path / "a")
    arrays = tmp_path / "a" / ARRAYS_FILE
    blob = bytearray(arrays.read_bytes())
    if damage == "bit flip":
        blob[len(blob) // 2] ^= 0x01  # inside an array's data: the file still parses
    elif damage == "truncated":
        blob = blob[: len(blob) - 100]
    else:
        KNNProposer(KNNConfig(scaling="raw")).fit(data).save(tmp_path / "b")
        blob = (tmp_path / "b" / ARRAYS_FILE).read_bytes()
    arrays.write_bytes(bytes(blob))
    with pytest.raises(ArtifactChecksumError, match=rf"{arrays}.*corrupted, truncated or from another"):
        KNNProposer.load(tmp_path / "a")


def test_malformed_meta_is_refused_with_the_file_named(tmp_path):
    KNNProposer().fit(_toy()).save(tmp_path / "a")
    meta_file = tmp_path / "a" / META_FILE
    meta = json.loads(meta_file.read_text())
    for bad, match in (
        ({**meta, "format": ARTIFACT_FORMAT + 1}, "artifact format"),
        ({**meta, "extra": 1}, "not a valid artifact description"),
        ({**meta, "settings": {"search": "ball"}}, "settings KNNConfig refuses"),
    ):
        meta_file.write_text(json.dumps(bad))
        with pytest.raises(ArtifactError, match=match) as err:
            KNNProposer.load(tmp_path / "a")
        assert str(tmp_path / "a") in str(err.value)
    meta_file.write_text("{not json")
    with pytest.raises(ArtifactError, match="not valid JSON"):
        KNNProposer.load(tmp_path / "a")


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")  # the bare pickle's: protocol 4, not torch's 2
def test_a_crafted_coco_checkpoint_is_refused_and_runs_nothing(tmp_path):
    torch = pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    data = _toy()
    marker = tmp_path / "MARKER"
    crafted = {"torch": tmp_path / "torch.pt", "pickle": tmp_path / "pickle.pt"}
    torch.save({"fingerprint": "x", "net": _Payload(marker)}, crafted["torch"])  # torch's zip format
    crafted["pickle"].write_bytes(_payload_bytes(marker))  # a bare pickle stream
    for path in crafted.values():
        with pytest.raises(ArtifactError, match=rf"{path} is not a CoCo checkpoint that can be read safely"):
            CoCoProposer(CoCoConfig(hidden=8, epochs=2)).fit(data, checkpoint=path)
        assert not marker.exists()
    wrong = tmp_path / "wrong.pt"
    torch.save({"fingerprint": "x"}, wrong)
    with pytest.raises(ArtifactError, match="entries of a CoCo checkpoint"):
        CoCoProposer(CoCoConfig(hidden=8, epochs=2)).fit(data, checkpoint=wrong)


def test_a_coco_checkpoint_loads_with_weights_only(tmp_path):
    torch = pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    checkpoint = tmp_path / "c.pt"
    CoCoProposer(CoCoConfig(hidden=8, epochs=3)).fit(_toy(), checkpoint=checkpoint, stop_after=1)
    saved = torch.load(checkpoint, weights_only=True)
    assert saved["epoch"] == 0 and isinstance(saved["opt"]["state"][0]["exp_avg"], torch.Tensor)


def test_evaluate_refits_an_old_cached_learner_instead_of_reading_it(tmp_path):
    """evaluate.py's learner cache: a pickle artifact is replaced by a fit, and its payload never runs."""
    from bookplace import fitted_learner
    from learners.base import ArrayData

    marker = tmp_path / "MARKER"
    folder = tmp_path / "knn_cache"
    folder.mkdir()
    (folder / "meta.json").write_text(json.dumps({"learner": "knn", "target": "x", "n_books": 3,
                                                  "data_size": 1, "format": 1, "settings": {}}))  # fmt: skip
    (folder / "state.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    rng = np.random.default_rng(0)
    data = ArrayData(rng.normal(size=(12, 17)), x=rng.normal(size=(12, 92)))
    with pytest.raises(LegacyArtifactError):
        fitted_learner("knn_mpcc", data, folder)
    learner = fitted_learner("knn_mpcc", data, folder, refit_legacy=True)
    assert not marker.exists() and not (folder / "state.pkl").exists()
    assert len(learner.propose(data.theta[0], 3)) == 3


def _tamper(folder: pathlib.Path, change_arrays=None, change_meta=None) -> None:
    """Edit an artifact's arrays or meta and rewrite its checksum, as a careful forger would."""
    arrays_file, meta_file = folder / ARRAYS_FILE, folder / META_FILE
    if change_arrays:
        with np.load(arrays_file) as npz:
            arrays = {k: npz[k] for k in npz.files}
        change_arrays(arrays)
        with open(arrays_file, "wb") as f:
            np.savez(f, **arrays)
    meta = json.loads(meta_file.read_text())
    if change_meta:
        change_meta(meta)
    meta["arrays_sha256"] = hashlib.sha256(arrays_file.read_bytes()).hexdigest()
    meta_file.write_text(json.dumps(meta))


def _nan_theta(a):
    a["theta"] = np.full_like(a["theta"], np.nan)


def _zero_scale(a):
    a["scale"] = np.zeros_like(a["scale"])


@pytest.mark.parametrize(
    "target, arrays, meta, says",
    [
        ("x", _nan_theta, None, "'theta' holds NaN"),
        ("x", _zero_scale, None, "scale must be positive"),
        ("x", None, lambda m: m.update(n_books=5), "array 'theta' has shape"),
        ("x", None, lambda m: m["settings"].update(target="binaries"), "must be 0 or 1"),
        ("binaries", None, lambda m: m["settings"].update(target="x"), None),  # 0/1 values are finite x
    ],
)
def test_values_are_checked_after_the_checksum(tmp_path, target, arrays, meta, says):
    KNNProposer(KNNConfig(target=target)).fit(_toy()).save(tmp_path / "a")
    _tamper(tmp_path / "a", arrays, meta)
    if says is None:
        KNNProposer.load(tmp_path / "a")  # well-formed values of another kind: loading cannot tell
        return
    with pytest.raises(ArtifactError, match=says):
        KNNProposer.load(tmp_path / "a")


def test_a_huge_arrays_file_is_refused_before_it_is_read(tmp_path):
    import time

    KNNProposer().fit(_toy()).save(tmp_path / "a")
    with open(tmp_path / "a" / ARRAYS_FILE, "r+b") as f:
        f.truncate(3 * 2**30)  # 3 GiB, sparse: reading it would take the memory
    start = time.perf_counter()
    with pytest.raises(ArtifactError, match="3072.0 MiB"):
        KNNProposer.load(tmp_path / "a")
    assert time.perf_counter() - start < 1.0


def test_a_member_that_unpacks_past_the_limit_is_refused_before_it_is_unpacked(tmp_path, monkeypatch):
    """A deflated member may claim far more than its file: the unpacked sizes are summed from the
    archive's directory first. The limit is lowered here (2 GiB in use) so the bomb stays small."""
    import zipfile

    import learners.base

    KNNProposer().fit(_toy()).save(tmp_path / "a")
    arrays_file = tmp_path / "a" / ARRAYS_FILE
    with zipfile.ZipFile(arrays_file, "a", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("bomb.npy", bytes(64 << 20))  # 64 MiB of zeros, deflated to about 64 KiB
    assert arrays_file.stat().st_size < 1 << 20
    _tamper(tmp_path / "a")  # the bomb kept, the checksum rewritten
    monkeypatch.setattr(learners.base, "MAX_ARTIFACT_BYTES", 32 << 20)
    with pytest.raises(ArtifactError, match="unpacks to 0.1 GiB"):
        KNNProposer.load(tmp_path / "a")
