"""Bad arguments and bad input files: one line on stderr naming the problem, exit 2, no traceback."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    (d / "short.json").write_text(json.dumps([[30.0, 40.0, 0.0]]))
    (d / "nan.json").write_text(json.dumps([[0.0] * 16 + [float("nan")]]))
    (d / "bad.json").write_text("{bad")
    (d / "theta.txt").write_text("1,2,3\n")
    res = d / "res"
    res.mkdir()
    rec = {"method": "constructive", "data_size": 0, "seed": 0, "n_books": 3, "theta": [1.0] * 17,
           "verified_success": True, "solver_success": True, "solve_time_s": 0.1}  # fmt: skip
    (res / "results.jsonl").write_text(json.dumps(rec) + "\nnot json\n")
    res2 = d / "res2"
    res2.mkdir()
    (res2 / "results.jsonl").write_text("[1, 2]\n")
    (d / "afile").write_text("a file where a folder belongs")
    res3 = d / "res3"
    res3.mkdir()
    (res3 / "results.jsonl").write_text(json.dumps({**rec, "verified_success": "yes"}) + "\n")
    (d / "res4" / "results.jsonl").mkdir(parents=True)
    for name, text in {"nojson": "{bad", "nospec": '{"n": 4}', "notadict": "[1]"}.items():
        (d / name).mkdir()
        (d / name / "meta.json").write_text(text)
    return d


EVALUATE = [
    (["--methods", "nope"], "unknown method"),
    (["--n-test", "0"], "--n-test"),
    (["--n-test", "-5"], "--n-test"),
    (["--jobs", "0"], "--jobs"),
    (["--n-books", "9"], "--n-books 9"),
    (["--seed", "-1000000"], "TEST_SEED_OFFSET"),
    (["--theta-file", "{d}/short.json"], "5N + 2"),
    (["--theta-file", "{d}/nan.json"], "non-finite"),
    (["--theta-file", "{d}/bad.json"], "bad.json cannot be read"),
    (["--theta-file", "{d}/missing.json"], "missing.json cannot be read"),
    (["--theta-file", "{d}/theta.txt"], ".npy, .json or .csv"),
    (["--summary-only", "--out", "{d}/res"], "line 2 is not JSON"),
    (["--summary-only", "--out", "{d}/res2"], "line 1 is not a result record"),
    (["--summary-only", "--out", "{d}/res3"], "bad verified_success"),
    (["--summary-only", "--out", "{d}/res4"], "is not a file"),
    (["--out", "{d}/afile"], "is a file, not a folder"),
    (["--out", "{d}/afile/sub"], "afile is a file"),
    (["--out", "/dev/null"], "is a file, not a folder"),
    (["--data-dir", "{d}/afile"], "--data-dir"),
]
TRAIN = [
    (["generate", "--n", "0"], "GenerationConfig.n "),
    (["generate", "--n", "2", "--jobs", "0"], "GenerationConfig.jobs"),
    (["generate", "--n", "2", "--n-books", "9"], "n_books"),
    (["generate", "--n", "2", "--seed-start", "-1"], "seed_start"),
    (["generate", "--n", "2", "--label", "foo"], "label"),
    (["fit", "--learner", "svm"], "--learner"),
    (["fit", "--data", "{d}/missing"], "no meta.json"),
    (["fit", "--data", "{d}/nojson"], "is not JSON"),
    (["fit", "--data", "{d}/nospec"], "no 'spec'"),
    (["fit", "--data", "{d}/notadict"], "no 'spec'"),
    (["export-minari", "--dataset-id", "bad", "--data", "{d}/nojson"], "dataset_id"),
    (["export-minari", "--method", "knn_mpcc", "--data", "{d}/missing"], "a folder with meta.json"),
    (["export-minari", "--data-path", "/dev/null"], "--data-path /dev/null is a file"),
    (["generate", "--n", "2", "--out", "{d}/afile"], "is a file, not a folder"),
    (["fit", "--out", "{d}/afile/x"], "afile is a file"),
]


def _run(script: str, argv: list[str], d: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    argv = [a.format(d=d) for a in argv]
    if script == "evaluate.py":
        defaults = {"--out": str(tmp_path / "out"), "--n-test": "1", "--methods": "constructive"}
        argv += [x for flag, value in defaults.items() if flag not in argv for x in (flag, value)]
    if script == "train.py" and argv[0] != "export-minari" and "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    return subprocess.run(
        [sys.executable, str(ROOT / script), *argv],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize(
    ("script", "argv", "says"),
    [("evaluate.py", a, s) for a, s in EVALUATE] + [("train.py", a, s) for a, s in TRAIN],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_a_bad_argument_or_file_is_one_line_and_exit_2(files, tmp_path, script, argv, says):
    out = _run(script, argv, files, tmp_path)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0], out.stderr
    assert not (tmp_path / "out" / "results.jsonl").exists()
    assert not (d := files / "missing").exists(), f"{d} was created"  # a bad --data is never labelled into
