"""Writes stay inside their folder and are all-or-nothing; reads of stored data are bounded."""

import json
import os

import numpy as np
import pytest

from learners.files import check_readable, replacing, write_atomically


def test_a_failed_write_leaves_the_old_content_and_no_temporary_file(tmp_path):
    target = tmp_path / "a.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), replacing(target, text=True) as (f, _):
        f.write("half of the new")
        raise RuntimeError("killed")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["a.json"]
    write_atomically(target, "new")
    assert target.read_text() == "new" and os.listdir(tmp_path) == ["a.json"]


def test_a_planted_symlink_never_redirects_a_write(tmp_path):
    from learners.base import ArtifactMeta, save_artifact

    victim = tmp_path / "victim"
    victim.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    for name in ("arrays.npz.tmp", "meta.json.tmp", ".arrays.npz.tmp", "arrays.npz"):
        (out / name).symlink_to(victim)  # the old predictable temporary names, and the target itself
    meta = ArtifactMeta(learner="knn", target="x", n_books=3, data_size=1)
    save_artifact(out, meta, {"x": np.zeros(3)})
    assert victim.read_text() == "precious"
    assert not (out / "arrays.npz").is_symlink() and (out / "arrays.npz").stat().st_size > 0


def test_evaluate_writes_no_file_through_a_planted_symlink(tmp_path):
    import bookplace.evaluation as evaluation

    victim = tmp_path / "victim"
    victim.write_text("precious")
    out = tmp_path / "out"
    out.mkdir()
    for name in ("results.tmp", "results.jsonl", ".identities.json.tmp", "identities.json"):
        (out / name).symlink_to(victim)
    evaluation.run(evaluation.EvalConfig(methods=("constructive",), n_test=1, out=out))
    assert victim.read_text() == "precious"
    lines = (out / "results.jsonl").read_text().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["method"] == "constructive"


def test_reads_refuse_devices_and_oversized_files_before_reading(tmp_path):
    with pytest.raises(ValueError, match="not a regular file"):
        check_readable("/dev/zero", 1 << 20, "a dataset shard")
    big = tmp_path / "big.npz"
    with open(big, "wb") as f:
        f.truncate(3 * 2**30)  # a sparse 3 GiB file: refused from its size alone
    with pytest.raises(ValueError, match="3072.0 MiB"):
        check_readable(big, 1 << 30, "a learner artifact's arrays")
    assert check_readable(tmp_path / "big.npz", 4 << 30, "x") == 3 * 2**30
