"""Pool workers end when their parent is killed with SIGKILL."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def _is_worker(pid: int) -> bool:
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie nobody reaps has exited


def _commands(out: Path) -> dict[str, tuple[list[str], int]]:
    """Each script on a job long enough to kill, and how many files in ``out`` show its workers at work."""
    generate = ["train.py", "generate", "--n", "400", "--shard-size", "2", "--jobs", "2", "--out", str(out),
                "--no-progress"]  # fmt: skip
    evaluate = ["evaluate.py", "--methods", "admm", "--n-test", "60", "--jobs", "2", "--out", str(out)]
    return {"generate": (generate, 4), "evaluate": (evaluate, 0)}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("script", ["generate", "evaluate"])
def test_pool_workers_exit_when_the_parent_is_killed(tmp_path, script):
    argv, files = _commands(tmp_path)[script]
    proc = subprocess.Popen(
        [sys.executable, *argv], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.time() + 90
        workers: list[int] = []
        # both workers spawned and at work (each shard is written by an initialised worker)
        while time.time() < deadline and (
            len(workers) < 2 or len(list(tmp_path.glob("shard_*.npz"))) < files
        ):
            workers = [c for c in _children(proc.pid) if _is_worker(c)]
            time.sleep(0.1)
        assert len(workers) == 2, f"no two workers appeared: children {_children(proc.pid)}"
        time.sleep(1.0)  # past their start-up
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        time.sleep(2.0)
        assert [w for w in workers if _alive(w)] == []
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # whatever of this test's process group is left
        except ProcessLookupError:
            pass


def test_a_script_without_a_main_guard_ends_fast_and_says_what_to_add(tmp_path):
    script = tmp_path / "plugin_no_guard.py"
    script.write_text(
        "from bookplace.commands import evaluate\n"
        f"evaluate.main(['--methods', 'constructive', '--n-test', '4', '--out', {str(tmp_path / 'out')!r}, "
        "'--jobs', '2', '--pictures', '0'])\n"
    )
    start = time.monotonic()
    out = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    took = time.monotonic() - start
    assert out.returncode == 2 and took < 60, (out.returncode, took)  # 8 s on a loaded 2-core machine
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("evaluate.py: a worker process died") and 'if __name__ == "__main__":' in last


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_worker_ends_generate_with_one_line_not_a_traceback(tmp_path):
    argv, _ = _commands(tmp_path)["generate"]
    proc = subprocess.Popen(
        [sys.executable, *argv], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.time() + 90
        workers: list[int] = []
        while time.time() < deadline and not workers:
            workers = [c for c in _children(proc.pid) if _is_worker(c)]
            time.sleep(0.1)
        assert workers, "no worker appeared"
        os.kill(workers[0], signal.SIGKILL)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, err
        assert "Traceback" not in err and err.strip().splitlines()[-1].startswith(
            "train.py generate: a worker"
        )
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
