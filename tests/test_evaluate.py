import json

import numpy as np

import evaluate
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
    from learners.dataset import GenerationConfig, generate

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
    from policies import register_policy

    register_policy("constructive_alias", "policies.pipelines:mpcc_constructive", overwrite=True)
    evaluate.main([*base, "--methods", "constructive_alias"])
    register_policy("constructive_alias", "policies.pipelines:constructive", overwrite=True)
    evaluate.main([*base, "--methods", "constructive_alias"])  # another factory under the same id
    alias = [r for r in _records(out / "results.jsonl") if r["method"] == "constructive_alias"]
    assert len(alias) == 4 and len({r["identity"] for r in alias}) == 2
    evaluate.main([*base, "--overwrite"])
    assert len(_records(out / "results.jsonl")) == 2
