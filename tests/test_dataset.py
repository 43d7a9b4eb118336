"""Offline data generation: rows, atomic shards, exact resume after a kill, spec checks, CLI."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bookplace.collect import GenerationConfig, generate
from bookshelf_env import TEST_SEED_OFFSET
from learners.dataset import FORMAT_VERSION, CorruptShardError, DatasetMismatchError, load

ROOT = Path(__file__).resolve().parents[1]


def tiny(**kw) -> GenerationConfig:
    base = dict(n=3, shard_size=2, jobs=1, progress=False)
    base.update(kw)
    return GenerationConfig(**base)


def test_training_seeds_may_not_cross_into_test_seeds():
    with pytest.raises(ValueError, match="TEST_SEED_OFFSET"):
        GenerationConfig(n=10, seed_start=TEST_SEED_OFFSET - 5)
    GenerationConfig(n=10, seed_start=TEST_SEED_OFFSET)  # a test set is fine


def test_generate_then_load_has_one_row_per_seed(tmp_path):
    summary = generate(tiny(), tmp_path)
    assert summary["complete"] and summary["rows_written"] == 3
    data = load(tmp_path, expect=tiny())
    assert list(data["seed"]) == [0, 1, 2]
    assert data["theta"].shape == (3, 17) and data["binaries"].shape == (3, 130)
    assert data["x"].shape[0] == 3 and data["placement"].shape == (3, 4, 3)
    assert set(np.unique(data["binaries"])) <= {0, 1}
    assert data["success"].dtype == bool and data["violations"].dtype.kind == "U"
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert meta["spec"]["format_version"] == FORMAT_VERSION and "git_commit" in meta


def test_a_stopped_run_resumes_with_exactly_the_requested_rows(tmp_path):
    first = generate(tiny(n=5, max_shards=1), tmp_path)
    assert first["rows_written"] == 2 and not first["complete"]
    with pytest.raises(DatasetMismatchError, match="incomplete"):
        load(tmp_path)
    assert len(load(tmp_path, allow_partial=True)) == 2
    second = generate(tiny(n=5), tmp_path)
    assert second["rows_written"] == 3 and second["complete"]
    data = load(tmp_path)
    assert list(data["seed"]) == [0, 1, 2, 3, 4]
    assert not list(tmp_path.glob(".tmp-*"))


def test_a_killed_process_resumes_with_nothing_lost_or_duplicated(tmp_path):
    cmd = [
        sys.executable,
        str(ROOT / "train.py"),
        "generate",
        "--n",
        "6",
        "--shard-size",
        "2",
        "--jobs",
        "1",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not list(tmp_path.glob("shard_*.npz")) and time.time() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 1 <= len(list(tmp_path.glob("shard_*.npz"))) < 3
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=120)
    data = load(tmp_path)
    assert list(data["seed"]) == list(range(6))


def test_other_settings_or_version_fail_clearly(tmp_path):
    generate(tiny(n=2), tmp_path)
    with pytest.raises(DatasetMismatchError, match="label"):
        generate(tiny(n=2, label="miqp"), tmp_path)
    with pytest.raises(DatasetMismatchError, match="shard_size"):
        load(tmp_path, expect=tiny(n=2, shard_size=1))
    meta = json.loads((tmp_path / "meta.json").read_text())
    meta["spec"]["format_version"] = FORMAT_VERSION + 1
    (tmp_path / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetMismatchError, match="format version"):
        load(tmp_path)


def test_a_ray_address_needs_the_ray_backend_and_a_name():
    with pytest.raises(ValueError, match="needs backend='ray'"):
        GenerationConfig(ray_address="auto")
    with pytest.raises(ValueError, match="ray_address must be None or a non-empty str"):
        GenerationConfig(backend="ray", ray_address="")
    GenerationConfig(backend="ray", ray_address="auto")  # joins the cluster `ray start` runs
    assert GenerationConfig(backend="ray", ray_address="auto").spec() == GenerationConfig().spec()


def test_cli_rejects_bad_arguments_with_a_message(tmp_path):
    out = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "generate", "--n", "0", "--out", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2 and "GenerationConfig.n" in out.stderr


@pytest.mark.slow
def test_ray_backend_writes_the_same_rows(tmp_path):
    pytest.importorskip("ray")
    generate(tiny(n=2, backend="ray", jobs=1), tmp_path / "ray")
    generate(tiny(n=2), tmp_path / "proc")
    a, b = load(tmp_path / "ray"), load(tmp_path / "proc")
    np.testing.assert_array_equal(a["binaries"], b["binaries"])
    np.testing.assert_allclose(a["objective"], b["objective"], rtol=1e-6)


# ---- corrupt shards: detected on load, labelled again on resume ----
SECOND = "shard_00000002_00002.npz"  # n=4, shard_size=2: seeds 2, 3


@pytest.fixture(scope="module")
def pristine(tmp_path_factory):
    directory = tmp_path_factory.mktemp("pristine")
    generate(tiny(n=4), directory)
    return directory


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _flip_a_bit(path: Path) -> None:
    blob = bytearray(path.read_bytes())
    blob[len(blob) // 2] ^= 0x01
    path.write_bytes(bytes(blob))


def _swap_in_the_first_shard(path: Path) -> None:
    shutil.copyfile(path.parent / "shard_00000000_00002.npz", path)


@pytest.mark.parametrize(
    "corrupt", [_truncate, _empty, _flip_a_bit, _swap_in_the_first_shard], ids=lambda f: f.__name__
)
def test_a_corrupt_shard_fails_load_and_is_labelled_again_on_resume(pristine, tmp_path, corrupt):
    directory = tmp_path / "data"
    shutil.copytree(pristine, directory)
    good = load(directory)["seed"].copy()
    corrupt(directory / SECOND)
    with pytest.raises(CorruptShardError, match=SECOND) as err:
        load(directory, allow_partial=True)
    assert err.value.path == directory / SECOND
    summary = generate(tiny(n=4), directory)
    assert summary["corrupt_shards"] == [SECOND]
    assert summary["rows_written"] == 2 and summary["complete"]
    again = load(directory)
    np.testing.assert_array_equal(again["seed"], good)
    np.testing.assert_array_equal(again["theta"], load(pristine)["theta"])


def test_shards_without_sidecars_are_checked_by_their_seeds(pristine, tmp_path):
    directory = tmp_path / "old"
    shutil.copytree(pristine, directory)
    for side in directory.glob("shard_*.npz.json"):
        side.unlink()
    assert list(load(directory)["seed"]) == [0, 1, 2, 3]  # an older dataset still loads
    _swap_in_the_first_shard(directory / SECOND)
    with pytest.raises(CorruptShardError, match=r"seeds 0\.\.1.*promises 2\.\.3"):
        load(directory)
    summary = generate(tiny(n=4), directory)
    assert summary["corrupt_shards"] == [SECOND] and summary["rows_written"] == 2
    assert len(list(directory.glob("shard_*.npz.json"))) == 2  # resume records the missing sidecars
    assert list(load(directory)["seed"]) == [0, 1, 2, 3]


def test_a_corrupt_shard_is_a_one_line_cli_error(pristine, tmp_path):
    directory = tmp_path / "data"
    shutil.copytree(pristine, directory)
    _truncate(directory / SECOND)
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "train.py"),
            "fit",
            "--data",
            str(directory),
            "--out",
            str(tmp_path / "k"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert SECOND in out.stderr and len(out.stderr.strip().splitlines()) == 1


def test_asking_for_more_solved_rows_than_the_data_has_is_an_error_not_fewer_rows(tmp_path):
    generate(tiny(n=3), tmp_path)
    data = load(tmp_path)
    solved = int(data["success"].sum())
    assert len(data.solved(solved).theta) == solved
    with pytest.raises(
        ValueError, match=f"{solved} verify-successful rows of 3, fewer than the {solved + 1}"
    ):
        data.solved(solved + 1)
