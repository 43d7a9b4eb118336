import json

import numpy as np
import pytest

from bookplace.commands import evaluate
from bookplace.evaluation import tables as report
from bookshelf_env import Instance, verify

FIELDS = {
    "method", "data_size", "seed", "theta", "instance", "placement", "verified_success",
    "solver_success", "objective", "cost", "solve_time_s", "trials", "violations",
}  # fmt: skip


def _records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_a_tiny_sweep_writes_every_file_with_the_schema(tmp_path):
    out = tmp_path / "eval"
    evaluate.main(["--quick", "--methods", "constructive", "--n-test", "4", "--out", str(out)])
    for name in (
        "results.jsonl",
        "summary.md",
        "summary.csv",
        "success_vs_data.png",
        "solve_times.png",
        "shelves_constructive.png",
        "report.html",
    ):
        assert (out / name).exists(), name
    records = _records(out / "results.jsonl")
    assert len(records) == 4
    for rec in records:
        assert FIELDS <= set(rec)
        assert set(rec["instance"]) >= {"shelf", "stored", "in_hand"}
        inst = Instance.from_dict(rec["instance"])
        np.testing.assert_allclose(rec["theta"], inst.theta)
        assert rec["verified_success"] == verify(inst, np.array(rec["placement"])).success
    assert "constructive" in (out / "summary.md").read_text()


def test_a_rerun_resumes_without_duplicates_and_drops_a_torn_line(tmp_path):
    out = tmp_path / "eval"
    argv = ["--methods", "constructive", "--n-test", "3", "--out", str(out)]
    evaluate.main(argv)
    path = out / "results.jsonl"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:2]) + "\n" + lines[2][:25])  # killed mid-write
    evaluate.main(argv)
    records = _records(path)
    assert sorted(r["seed"] for r in records) == sorted({r["seed"] for r in records})
    assert len(records) == 3


def test_a_theta_file_skips_methods_that_need_the_before_scene(tmp_path, instances):
    thetas = tmp_path / "thetas.json"
    thetas.write_text(json.dumps([inst.theta.tolist() for inst in instances[:2]]))
    out = tmp_path / "eval"
    evaluate.main(["--methods", "constructive", "--theta-file", str(thetas), "--out", str(out)])
    records = _records(out / "results.jsonl")
    assert [r["seed"] for r in records] == [0, 1]
    assert all(r["instance"]["before_placement"] is None for r in records)


def test_unknown_methods_are_refused_with_the_list():
    import pytest

    with pytest.raises(ValueError, match="available"):
        evaluate.parse_args(["--methods", "nope"])


def test_a_data_driven_method_makes_its_training_data_on_demand(tmp_path):
    data_dir = tmp_path / "data"
    out = tmp_path / "eval"
    argv = ["--methods", "knn_mpcc", "--sizes", "2", "--n-test", "2", "--data-dir", str(data_dir),
            "--out", str(out)]  # fmt: skip
    from bookplace.collect import GenerationConfig, generate

    generate(GenerationConfig(n=4, shard_size=2, jobs=1, progress=False), data_dir / "n3_mpcc")
    evaluate.main(argv)
    records = _records(out / "results.jsonl")
    assert {(r["method"], r["data_size"]) for r in records} == {("knn_mpcc", 2)}
    assert all(1 <= r["trials"] <= 2 for r in records)  # at most 2 distinct neighbours exist
    for rec in records:
        inst = Instance.from_dict(rec["instance"])
        if rec["placement"] is not None:
            assert rec["verified_success"] == verify(inst, np.array(rec["placement"])).success


def test_a_rerun_with_another_n_or_setting_computes_new_records(tmp_path):
    out = tmp_path / "eval"
    base = ["--methods", "constructive", "--n-test", "2", "--out", str(out), "--pictures", "0"]
    evaluate.main(base)
    first = _records(out / "results.jsonl")
    evaluate.main(base)  # the same settings: resumed, nothing recomputed
    assert _records(out / "results.jsonl") == first
    evaluate.main([*base, "--n-books", "2"])  # another N: new records, not the N = 3 ones
    records = _records(out / "results.jsonl")
    assert len(records) == 4
    n2 = [r for r in records if r["n_books"] == 2]
    assert len(n2) == 2 and {r["identity"] for r in n2}.isdisjoint({r["identity"] for r in first})
    for rec in n2:
        assert len(rec["theta"]) == 5 * 2 + 2
    from bookplace import register_policy

    register_policy("constructive_alias", "bookplace.policies.pipelines:mpcc_constructive", overwrite=True)
    evaluate.main([*base, "--methods", "constructive_alias"])
    register_policy("constructive_alias", "bookplace.policies.pipelines:constructive", overwrite=True)
    evaluate.main([*base, "--methods", "constructive_alias"])  # another factory under the same id
    alias = [r for r in _records(out / "results.jsonl") if r["method"] == "constructive_alias"]
    assert len(alias) == 4 and len({r["identity"] for r in alias}) == 2
    # and the second factory really ran: its policy was not reused from the first main() call
    assert sorted(r["mpcc_strategy"] is None for r in alias) == [False, False, True, True]
    evaluate.main([*base, "--overwrite"])
    assert len(_records(out / "results.jsonl")) == 2


def test_env_v1_judges_with_v1s_verifier_as_new_records(tmp_path, capsys):
    from bookshelf_env import Instance, Tolerances

    out = tmp_path / "eval"
    base = ["--methods", "constructive", "--n-test", "3", "--out", str(out), "--pictures", "0"]
    evaluate.main(base)
    evaluate.main([*base, "--env", "v1"])
    records = _records(out / "results.jsonl")
    v0 = [r for r in records if r["env"] == "BookPlace-v0"]
    v1 = [r for r in records if r["env"] == "BookPlace-v1"]
    assert len(v0) == len(v1) == 3
    assert {r["identity"] for r in v0}.isdisjoint({r["identity"] for r in v1})
    for rec in v1:
        inst = Instance.from_dict(rec["instance"])
        verdict = verify(inst, np.array(rec["placement"]), Tolerances.v1())
        assert rec["verified_success"] == verdict.success
    assert "BookPlace-v1" in (out / "summary.md").read_text()
    with pytest.raises(SystemExit) as exc:
        evaluate.main([*base, "--env", "v2"])
    assert exc.value.code == 2 and "--env must be one of ['v0', 'v1']" in capsys.readouterr().err


def test_the_gap_column_is_to_the_shipped_best_known_lowered_by_a_reference_run(tmp_path, capsys):
    from bookplace.evaluation.reference import shipped_reference

    shipped = shipped_reference(3).objectives
    base = ["--methods", "constructive", "--n-test", "3", "--pictures", "0"]
    evaluate.main([*base, "--out", str(tmp_path / "a")])
    assert "avg gap to shipped best known" in (tmp_path / "a" / "summary.md").read_text()
    records = _records(tmp_path / "a" / "results.jsonl")
    ok = [r for r in records if r["verified_success"]]
    row = _summary_rows(tmp_path / "a")[0]
    expected = np.mean([report.objective_gap(r["objective"], shipped[r["seed"]]) for r in ok])
    assert row["avg_gap"] == f"{expected:.2%}" and row["gap_reference"] == "shipped best known"
    # a reference run whose records are 1 % better on the same instances lowers the best known
    ref = tmp_path / "ref"
    ref.mkdir()
    with open(ref / "results.jsonl", "w") as f:
        for rec in records:
            f.write(json.dumps({**rec, "method": "other", "objective": rec["objective"] * 1.01}) + "\n")
            # judged by another env's verifier: not a best known for these records
            f.write(
                json.dumps({**rec, "method": "v1", "env": "BookPlace-v1", "objective": rec["objective"] * 2})
                + "\n"
            )
    evaluate.main([*base, "--out", str(tmp_path / "a"), "--summary-only", "--reference", str(ref)])
    best = {r["seed"]: min(shipped[r["seed"]], 1.01 * r["objective"]) for r in ok}
    expected = np.mean([report.objective_gap(r["objective"], best[r["seed"]]) for r in ok])
    assert _summary_rows(tmp_path / "a")[0]["avg_gap"] == f"{expected:.2%}"
    assert "avg gap to shipped best known and --reference" in (tmp_path / "a" / "summary.md").read_text()
    with pytest.raises(SystemExit):
        evaluate.main([*base, "--out", str(tmp_path / "a"), "--summary-only", "--reference", str(tmp_path)])
    assert "no results.jsonl" in capsys.readouterr().err
    # another test set (seeds from TEST_SEED_OFFSET + 400): no shipped reference, the run's own best
    evaluate.main([*base, "--seed", "400", "--out", str(tmp_path / "b")])
    row = _summary_rows(tmp_path / "b")[0]
    assert row["avg_gap"] == "0.00%" and row["gap_reference"] == "best in this run"  # its own best known
    assert "avg gap to best in this run" in (tmp_path / "b" / "summary.md").read_text()


def test_a_bare_run_says_what_it_would_run_and_asks_for_methods(tmp_path, capsys):
    from bookplace.policies.registry import available_policies

    out = tmp_path / "bare"
    with pytest.raises(SystemExit) as exc:
        evaluate.main(["--out", str(out), "--data-dir", str(tmp_path / "data")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and not out.exists()  # nothing ran
    assert f"{len(available_policies())} methods" in err and "400 test instances" in err
    assert "solves, roughly" in err and "plus labelling about" in err  # no training data cached there
    assert "--methods all" in err and "--quick" in err
    assert evaluate.parse_args(["--methods", "all"]).methods == tuple(available_policies())
    assert evaluate.parse_args(["--quick"]).methods  # not bare: the quick methods


@pytest.mark.slow  # 12 s: labels from several starts, then a fit
def test_label_best_trains_on_its_own_dataset_as_new_records(tmp_path):
    from learners.dataset import load

    data = tmp_path / "data"
    base = ["--methods", "knn_exact", "--sizes", "2", "--n-test", "2", "--pictures", "0", "--jobs", "1",
            "--data-dir", str(data), "--out", str(tmp_path / "out")]  # fmt: skip
    evaluate.main([*base, "--label", "best"])
    best = load(data / "n3_best")
    assert "label_start" in best.columns and best["success"].sum() >= 2
    assert not (data / "n3_mpcc").exists()
    records = _records(tmp_path / "out" / "results.jsonl")
    assert len(records) == 2 and all(r["verified_success"] for r in records)


def _summary_rows(out):
    import csv

    with open(out / "summary.csv") as f:
        return list(csv.DictReader(f))


def _fit_knn(tmp_path, target="x"):
    """A KNN artifact as train.py fit writes it, on a 4-row N = 3 dataset; returns its folder."""
    from bookplace.collect import GenerationConfig, generate
    from bookplace.commands import train

    data = tmp_path / "data"
    if not (data / "meta.json").exists():
        generate(GenerationConfig(n=4, shard_size=2, jobs=1, progress=False), data)
    out = tmp_path / f"knn_{target}"
    argv = ["fit", "--learner", "knn", "--target", target, "--data", str(data), "--out", str(out)]
    assert train.main(argv) == 0
    return out


def test_a_trained_learner_is_evaluated_from_its_artifact_without_refitting(tmp_path):
    import pytest

    from learners.knn import KNNProposer

    artifact = _fit_knn(tmp_path)
    size = KNNProposer.load(artifact).data_size
    out = tmp_path / "eval"
    argv = ["--methods", "knn_mpcc", "--learner-path", str(artifact), "--n-test", "2", "--out", str(out),
            "--data-dir", str(tmp_path / "no_data_here"), "--pictures", "0"]  # fmt: skip
    evaluate.main(argv)
    assert not (tmp_path / "no_data_here").exists()  # nothing labelled, nothing fitted or cached
    records = _records(out / "results.jsonl")
    assert len(records) == 2
    assert {(r["method"], r["data_size"], r["learner_path"]) for r in records} == {
        ("knn_mpcc", size, str(artifact))
    }
    for rec in records:
        if rec["placement"] is not None:
            inst = Instance.from_dict(rec["instance"])
            assert rec["verified_success"] == verify(inst, np.array(rec["placement"])).success
    evaluate.main(argv)  # resumed: the artifact is part of the records' identity
    assert _records(out / "results.jsonl") == records
    with pytest.raises(ValueError, match="data-driven methods only"):
        evaluate.parse_args(["--methods", "constructive", "--learner-path", str(artifact)])


def test_an_artifact_of_another_n_or_learner_kind_is_refused_naming_both(tmp_path, capsys):
    import pytest

    artifact = _fit_knn(tmp_path)
    binaries = _fit_knn(tmp_path, "binaries")
    base = ["--n-test", "1", "--out", str(tmp_path / "eval"), "--pictures", "0"]
    cases = [
        (["--methods", "knn_mpcc", "--learner-path", str(artifact), "--n-books", "2"],
         "fitted for N = 3 stored books, not N = 2"),
        (["--methods", "coco_miqp", "--learner-path", str(artifact)], "holds a 'knn' learner, not 'coco'"),
        (["--methods", "knn_mpcc", "--learner-path", str(binaries)],
         "target='binaries' where 'knn_mpcc' needs target='x'"),
        (["--methods", "knn_mpcc", "--learner-path", str(tmp_path / "nothing")], "no learner artifact"),
    ]  # fmt: skip
    for argv, message in cases:
        with pytest.raises(SystemExit) as stop:
            evaluate.main([*base, *argv])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert message in err and "--learner-path" in err, err
    results = tmp_path / "eval" / "results.jsonl"
    assert not results.exists() or not _records(results)  # refused before anything was solved
