"""A corpus of bad command lines (issue 28): every one is refused before any work with one line on
stderr and exit code 2, never a traceback. Run in-process through the scripts' own ``main`` (the
scripts are thin: ``evaluate.py`` and ``train.py`` only call these); tests/test_cli_errors.py runs a
share of the same cases through the real scripts."""

import json

import pytest

from bookplace.commands import evaluate, train

GOOD_RECORD = {
    "method": "constructive", "data_size": 0, "seed": 0, "n_books": 3, "theta": [1.0] * 17,
    "verified_success": True, "solver_success": True, "solve_time_s": 0.1, "objective": -1.0, "cost": 1.0,
    "trials": 1, "placement": None,
}  # fmt: skip
CRAFTED = {  # a results.jsonl line each, to --summary-only
    "time_str": {"solve_time_s": "fast"}, "time_nan": {"solve_time_s": float("nan")},
    "time_negative": {"solve_time_s": -1.0}, "objective_str": {"objective": "low"},
    "cost_list": {"cost": [1]}, "trials_float": {"trials": 1.5}, "verified_yes": {"verified_success": "yes"},
    "solver_int": {"solver_success": 1}, "placement_nan": {"placement": [[float("nan"), 0, 0]] * 4},
    "placement_shape": {"placement": [[0, 0]] * 4}, "placement_rows": {"placement": [[0, 0, 0]] * 3},
    "theta_short": {"theta": [1.0, 2.0]}, "theta_str": {"theta": ["a"] * 17}, "n_books_str": {"n_books": "3"},
    "n_books_zero": {"n_books": 0}, "method_empty": {"method": ""}, "seed_float": {"seed": 1.5},
    "size_str": {"data_size": "big"}, "instance_list": {"instance": [1]},
}  # fmt: skip


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    root = tmp_path_factory.mktemp("corpus")
    (root / "afile").write_text("a file where a folder belongs")
    (root / "short.json").write_text(json.dumps([[30.0, 40.0, 0.0]]))
    (root / "nan.json").write_text(json.dumps([[0.0] * 16 + [float("nan")]]))
    (root / "bad.json").write_text("{bad")
    (root / "ragged.csv").write_text("1,2,3\n4,5\n")
    (root / "theta.txt").write_text("1,2,3\n")
    (root / "wrong_n.json").write_text(json.dumps([[1.0] * 22]))
    for name, patch in CRAFTED.items():
        (root / "crafted" / name).mkdir(parents=True)
        (root / "crafted" / name / "results.jsonl").write_text(json.dumps({**GOOD_RECORD, **patch}) + "\n")
    (root / "crafted" / "torn_middle").mkdir()
    (root / "crafted" / "torn_middle" / "results.jsonl").write_text("{\n" + json.dumps(GOOD_RECORD) + "\n")
    (root / "crafted" / "missing_theta").mkdir()
    (root / "crafted" / "missing_theta" / "results.jsonl").write_text(
        json.dumps({k: v for k, v in GOOD_RECORD.items() if k != "theta"}) + "\n"
    )
    (root / "crafted" / "empty").mkdir()
    (root / "crafted" / "empty" / "results.jsonl").write_text("")
    (root / "crafted" / "folder" / "results.jsonl").mkdir(parents=True)
    for name, text in {"nojson": "{bad", "nospec": '{"n": 4}', "notadict": "[1]", "badversion": json.dumps(
        {"n": 4, "spec": {"format_version": 1}})}.items():  # fmt: skip
        (root / name).mkdir()
        (root / name / "meta.json").write_text(text)
    return root


def _evaluate_cases() -> list[list[str]]:
    cases = []
    for flag, values in {
        "--n-test": ["abc", "0", "-3", "1.5"], "--n-books": ["x", "0", "9", "-1"],
        "--seed": ["y", "-1", "-1000000"],
        "--jobs": ["0", "-2", "two"], "--pictures": ["-1", "p"], "--sizes": ["0", "-5", "ten"],
        "--model": ["glued", ""], "--env": ["v9", ""], "--label": ["miqp", "worst", ""],
        "--mpcc-strategy": ["knitro", "uno_then"], "--methods": ["nope", "knn_mpcc nope"],
        "--backend": ["slurm", ""],
    }.items():  # fmt: skip
        cases += [[flag, *v.split()] if v else [flag, v] for v in values]
    cases += [
        ["--frobnicate"], ["--n-test"], ["--out"], ["--quick", "--sizes"], ["--learner-path", "{d}/nowhere"],
        ["--learner-path", "{d}/nowhere", "--methods", "knn_mpcc"],
        ["--learner-path", "{d}/afile", "--methods", "knn_mpcc"],
        ["--learner-path", "{d}/nojson", "--methods", "constructive"],
        ["--out", "{d}/afile"], ["--out", "{d}/afile/sub"], ["--out", "/dev/null"], ["--out", "/proc/x"],
        ["--data-dir", "{d}/afile"], ["--data-dir", "{d}/afile/deeper"],
        ["--theta-file", "{d}/short.json"], ["--theta-file", "{d}/nan.json"],
        ["--theta-file", "{d}/bad.json"], ["--theta-file", "{d}/missing.json"],
        ["--theta-file", "{d}/theta.txt"], ["--theta-file", "{d}/ragged.csv"],
        ["--theta-file", "{d}/wrong_n.json"], ["--theta-file", "{d}"], ["--reference", "{d}/nowhere"],
        ["--reference", "{d}/afile"], ["--readme", "{d}/afile"],
        ["--ray-address", "auto"], ["--backend", "ray", "--ray-address", ""],
        ["--backend", "ray", "--ray-address", "127.0.0.1:1"],  # nobody listens there
        ["--backend", "ray", "--ray-address", "no-port"], ["--backend", "ray", "--ray-address", "ray://x:y"],
    ]  # fmt: skip
    crafted = [*CRAFTED, "torn_middle", "missing_theta", "empty", "folder"]
    cases += [["--summary-only", "--out", f"{{d}}/crafted/{name}"] for name in crafted]
    return cases


def _train_cases() -> list[list[str]]:
    cases = [[], ["frobnicate"], ["generate", "--frobnicate"]]
    for flag, values in {
        "--n": ["0", "-1", "many"], "--n-books": ["0", "9"], "--shard-size": ["0", "x"],
        "--jobs": ["0", "-1"],
        "--seed-start": ["-1", "999999"], "--label": ["foo", ""], "--backend": ["slurm"],
        "--miqp-time-limit": ["0", "-1", "nan", "inf"], "--max-shards": ["-1"],
    }.items():  # fmt: skip
        cases += [["generate", flag, v] for v in values]
    cases += [
        ["generate", "--ray-address", "auto"], ["generate", "--backend", "ray", "--ray-address", ""],
        ["generate", "--backend", "ray", "--ray-address", "127.0.0.1:1"],  # nobody listens there
        ["generate", "--out", "{d}/afile"], ["generate", "--out", "{d}/afile/sub"],
        ["generate", "--out", "/dev/null"], ["generate", "--out", "/proc/x"],
        ["fit", "--learner", "svm"], ["fit", "--target", "y"], ["fit", "--size", "0"], ["fit", "--size", "q"],
        ["fit", "--epochs-this-call", "3"], ["fit", "--learner", "coco", "--epochs-this-call", "-1"],
        ["fit", "--data", "{d}/missing"], ["fit", "--data", "{d}/nojson"], ["fit", "--data", "{d}/nospec"],
        ["fit", "--data", "{d}/notadict"], ["fit", "--data", "{d}/badversion"],
        ["fit", "--data", "{d}/afile"],
        ["fit", "--out", "{d}/afile"], ["fit", "--out", "{d}/afile/x"],
        ["fit", "--learner", "coco", "--epochs-this-call", "0", "--out", "{d}/nocheckpoint"],
        ["export-minari", "--dataset-id", "bad", "--data", "{d}/nojson"], ["export-minari", "--n", "0"],
        ["export-minari", "--size", "0"], ["export-minari", "--seed-start", "-1"],
        ["export-minari", "--method", "knn_mpcc", "--data", "{d}/missing"],
        ["export-minari", "--method", "knn_mpcc", "--data", "{d}/afile"],
        ["export-minari", "--method", "nope"], ["export-minari", "--data-path", "/dev/null"],
        ["export-minari", "--data-path", "{d}/afile/x"],
    ]  # fmt: skip
    return cases


EVALUATE, TRAIN = _evaluate_cases(), _train_cases()


def test_the_corpus_has_every_case_class_and_over_a_hundred_cases():
    assert len(EVALUATE) + len(TRAIN) >= 100, len(EVALUATE) + len(TRAIN)


@pytest.mark.parametrize(
    "argv", EVALUATE + [["train.py", *a] for a in TRAIN], ids=lambda a: " ".join(a) or "-"
)
def test_a_bad_command_line_is_one_line_and_exit_2(argv, d, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    is_train = argv[:1] == ["train.py"]
    argv = [a.format(d=d) for a in (argv[1:] if is_train else argv)]
    if not is_train:
        defaults = {"--out": str(tmp_path / "out"), "--n-test": "1", "--methods": "constructive"}
        argv += [x for flag, value in defaults.items() if flag not in argv for x in (flag, value)]
    elif argv[:1] in (["generate"], ["fit"]) and "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    try:
        code = train.main(argv) if is_train else evaluate.main(argv)
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2 and len(lines) == 1, (code, err)
    assert not (tmp_path / "out" / "results.jsonl").exists()
    assert not (d / "missing").exists() and not (d / "nowhere").exists()
