"""evaluate.py --backend ray (issue 31): the same records as the process backend, a clear line when
Ray is missing or its cluster out of reach, and on a local cluster of two nodes a lost node (or a
killed driver) followed by a resume gives every record exactly once.

The slow tests start their own Ray (a private one in-process, or ``ray start`` nodes through
``bookplace.cluster.LocalCluster``) and stop it."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bookplace.cluster import free_port
from bookplace.commands import evaluate
from bookplace.evaluation import EvalConfig
from bookplace.evaluation.records import untimed

ROOT = Path(__file__).resolve().parent.parent
METHODS = ("constructive", "knn_exact", "mpcc_manual")  # one data-driven, one slow enough to kill mid-sweep


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def _is_json(line: str) -> bool:
    try:
        json.loads(line)
    except json.JSONDecodeError:
        return False
    return True


def _untimed(path: Path) -> dict[tuple, dict]:
    out: dict[tuple, dict] = {}
    for line in _lines(path):
        rec = json.loads(line)
        key = (rec["method"], rec["data_size"], rec["seed"])
        assert key not in out, f"{key} recorded twice in {path}"
        out[key] = untimed(rec)
    return out


def test_the_ray_backend_without_ray_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    argv = ["--methods", "constructive", "--n-test", "1", "--backend", "ray", "--out", str(tmp_path / "o")]
    with pytest.raises(SystemExit) as e:
        evaluate.main(argv)
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert e.value.code == 2 and len(err) == 1, err
    assert "pip install 'bookplace[cluster]'" in err[0]
    assert not (tmp_path / "o" / "results.jsonl").exists()


def test_an_address_nobody_answers_is_one_line_and_exit_2_at_once(tmp_path, capsys):
    pytest.importorskip("ray")
    address = f"127.0.0.1:{free_port()}"
    start = time.perf_counter()
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--methods", "constructive", "--n-test", "1", "--backend", "ray", "--ray-address",
                       address, "--out", str(tmp_path / "o")])  # fmt: skip
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert e.value.code == 2 and len(err) == 1, err
    assert f"cannot join the Ray cluster at {address}" in err[0] and "ray start --head" in err[0]
    assert time.perf_counter() - start < 15  # Ray alone retries a dead address for minutes


def test_the_ray_flags_are_checked():
    with pytest.raises(ValueError, match="needs --backend ray"):
        EvalConfig(ray_address="auto")
    with pytest.raises(ValueError, match="--backend must be one of"):
        EvalConfig(backend="slurm")
    with pytest.raises(ValueError, match="must name a cluster"):
        EvalConfig(backend="ray", ray_address="")


def test_a_learner_shipped_as_its_artifact_files_proposes_as_the_fitted_one():
    """What the object store carries of a learner (its artifact's files, no pickle) loads back into
    a learner with the same candidates: the Ray workers' policies equal the driver's."""
    from bookplace.evaluation.distributed import pack_learner, unpack_learner
    from bookplace.policies.registry import fitted_learner
    from learners.base import ArrayData

    rng = np.random.default_rng(0)
    theta = rng.normal(size=(12, 17))
    data = ArrayData(theta=theta, x=rng.normal(size=(12, 92)), binaries=rng.integers(0, 2, (12, 130)))
    for method in ("knn_mpcc", "knn_exact"):
        fitted = fitted_learner(method, data)
        packed = pack_learner(fitted)
        assert packed["kind"] == "artifact" and set(packed["files"]) == {"meta.json", "arrays.npz"}
        shipped = unpack_learner(method, 3, packed)
        for row in theta[:4] + 0.01:
            a, b = fitted.propose(row, 3), shipped.propose(row, 3)
            assert len(a) == len(b)
            for x, y in zip(a, b, strict=True):
                np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert unpack_learner("constructive", 3, pack_learner(None)) is None


# ---- slow: a real Ray ----


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    """A data folder with the training rows of knn_exact at size 5, and the process backend's
    records of :data:`METHODS` on 20 instances (the reference)."""
    root = tmp_path_factory.mktemp("ray_sweep")
    config = EvalConfig(methods=METHODS, sizes=(5,), n_test=20, pictures=0, data_dir=root / "data",
                        out=root / "process")  # fmt: skip
    from bookplace.evaluation.sweep import run

    run(config)
    return root


@pytest.mark.slow
def test_a_private_ray_writes_the_process_backends_records_building_each_policy_once_per_worker(labelled):
    """One Ray CPU: the one worker solves the chunks in the order the process backend's one process
    does, so every non-timing field is equal. (With more workers either backend's kept PIQP solvers
    see other instances before a given one: placements of the exact re-solve then may differ by
    less than 1e-6 px, :func:`_close`.)"""
    pytest.importorskip("ray")
    from bookplace.evaluation.sweep import run

    stats: dict = {}
    config = EvalConfig(methods=METHODS, sizes=(5,), n_test=20, pictures=0, data_dir=labelled / "data",
                        out=labelled / "ray", backend="ray", jobs=1)  # fmt: skip
    run(config, stats)
    assert _untimed(labelled / "ray" / "results.jsonl") == _untimed(labelled / "process" / "results.jsonl")
    tasks = stats["tasks"]
    assert len(tasks) == 3 * 20 // 5 and {t["bookplace"] for t in tasks} == {str(ROOT)}
    workers = {t["pid"] for t in tasks}
    assert sum(t["built"] for t in tasks) == 3 * len(workers) == 3  # each policy once on the one worker


def _close(a: dict[tuple, dict], b: dict[tuple, dict]) -> None:
    """The same records but for the last digits of floats: the verdicts, statuses, trials and every
    other field equal; placement, objective and cost within 1e-6."""
    assert a.keys() == b.keys()
    floats = ("placement", "objective", "cost")
    for key in a:
        x, y = a[key], b[key]
        assert {k: v for k, v in x.items() if k not in floats} == {
            k: v for k, v in y.items() if k not in floats
        }
        for k in floats:
            assert (x[k] is None) == (y[k] is None), (key, k)
            if x[k] is not None:
                np.testing.assert_allclose(x[k], y[k], rtol=1e-9, atol=1e-6, err_msg=f"{key} {k}")


def _sweep_command(out: Path, data: Path, address: str) -> list[str]:
    return [sys.executable, str(ROOT / "evaluate.py"), "--methods", *METHODS, "--sizes", "5", "--n-test",
            "20", "--pictures", "0", "--data-dir", str(data), "--out", str(out), "--backend", "ray",
            "--ray-address", address]  # fmt: skip


def _env() -> dict[str, str]:
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    return dict(os.environ, PYTHONPATH=path, MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy")


def _wait_for_records(path: Path, proc: subprocess.Popen, at_least: int, timeout_s: float = 240) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        if len(_lines(path)) >= at_least:
            return len(_lines(path))
        time.sleep(0.2)
    raise AssertionError(f"{path}: fewer than {at_least} records before the sweep ended or {timeout_s} s")


@pytest.mark.slow
def test_on_two_nodes_a_lost_node_or_a_killed_driver_then_a_resume_gives_every_record_once(labelled):
    pytest.importorskip("ray")
    from bookplace.cluster import LocalCluster

    reference = _untimed(labelled / "process" / "results.jsonl")
    with LocalCluster(cpus=(1, 1)) as cluster:
        # a worker node dies mid-sweep: Ray reruns its tasks on the head (or the driver stops with one
        # line), and the resume adds exactly what is missing
        out = labelled / "lost_node"
        proc = subprocess.Popen(_sweep_command(out, labelled / "data", cluster.address), env=_env(),
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
        _wait_for_records(out / "results.jsonl", proc, 15)
        cluster.kill_node(1)
        _, err = proc.communicate(timeout=600)
        assert proc.returncode in (0, 2), err[-3000:]
        before = _lines(out / "results.jsonl")
        resumed = subprocess.run(_sweep_command(out, labelled / "data", cluster.address), env=_env(),
                                 capture_output=True, text=True, timeout=600)  # fmt: skip
        assert resumed.returncode == 0, resumed.stderr[-3000:]
        after = _lines(out / "results.jsonl")
        assert after[: len(before)] == before  # nothing written was recomputed or rewritten
        _close(_untimed(out / "results.jsonl"), reference)  # every record once, the process backend's

        # the driver is killed mid-sweep (the one node left runs on): the resume loses nothing
        out = labelled / "killed_driver"
        proc = subprocess.Popen(_sweep_command(out, labelled / "data", cluster.address), env=_env(),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        _wait_for_records(out / "results.jsonl", proc, 15)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        before = [line for line in _lines(out / "results.jsonl") if _is_json(line)]  # less a torn last line
        resumed = subprocess.run(_sweep_command(out, labelled / "data", cluster.address), env=_env(),
                                 capture_output=True, text=True, timeout=600)  # fmt: skip
        assert resumed.returncode == 0, resumed.stderr[-3000:]
        assert set(before) <= set(_lines(out / "results.jsonl"))
        _close(_untimed(out / "results.jsonl"), reference)
