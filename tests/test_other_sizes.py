"""N = 2 and N = 5: the dataset, the policies' solve and predict, evaluate.py and the env agree with
each other and with ``verify`` (Minari's export at these N: tests/test_minari_export.py)."""

import json

import gymnasium as gym
import numpy as np
import pytest

from bookplace import make_policy
from bookplace.collect import GenerationConfig, generate
from bookplace.commands import evaluate
from bookshelf_env import GeneratorConfig, Instance, sample_instance, shelf_for, verify
from learners.dataset import load

SIZES = [2, 5]


@pytest.fixture(scope="module", params=SIZES)
def labelled(request, tmp_path_factory):
    """(N, the data folder, its rows): four MPCC-labelled rows at N."""
    n = request.param
    folder = tmp_path_factory.mktemp(f"n{n}") / f"n{n}_mpcc"
    generate(GenerationConfig(n=4, n_books=n, shard_size=2, jobs=1, progress=False), folder)
    return n, folder, load(folder)


def test_the_label_policy_reproduces_the_dataset_and_verify_agrees(labelled):
    n, _, rows = labelled
    policy = make_policy("mpcc_manual", n_books=n)  # what labels an MPCC dataset
    for i, seed in enumerate(rows["seed"]):
        inst = sample_instance(np.random.default_rng(int(seed)), GeneratorConfig(n_books=n))
        assert inst.shelf == shelf_for(n)
        np.testing.assert_allclose(inst.theta, rows["theta"][i])
        result = policy.solve(inst)
        if result.placement is None:
            assert not np.isfinite(rows["placement"][i]).all()
            continue
        np.testing.assert_allclose(result.placement[:, :2], rows["placement"][i][:, :2], atol=1e-6)
        assert verify(inst, result.placement).success == bool(rows["success"][i])


def test_predict_from_theta_alone_acts_in_the_env_as_the_dataset_says(labelled):
    """A learner fitted on the rows, asked by Θ alone, proposes each row's own solution first: its
    action, stepped in the env of that N, succeeds exactly where the stored label did."""
    n, _, rows = labelled
    train = rows.solved()
    if len(train.theta) == 0:
        pytest.skip("no solved row to fit on")
    policy = make_policy("knn_mpcc", n_books=n, data=train, k=1)
    env = gym.make("BookPlace-v0", n_books=n)
    for seed in train.meta["seeds"]:
        obs, info = env.reset(seed=int(seed))
        action, _ = policy.predict(obs)
        _, reward, _, _, step = env.step(action)
        placement = step["placement"]
        assert step["success"] == verify(env.unwrapped.instance, placement).success
        assert step["success"], f"N = {n}, seed {seed}: the stored solution's own warm start failed"
        assert reward > -1


def test_evaluate_at_n_writes_records_that_verify_and_the_dataset_agree_with(labelled, tmp_path):
    n, folder, rows = labelled
    data_dir = folder.parent
    thetas = tmp_path / "thetas.json"
    thetas.write_text(json.dumps(rows["theta"].tolist()))
    size = int(rows["success"].sum())
    if size == 0:
        pytest.skip("no solved row to fit on")
    out = tmp_path / "eval"
    evaluate.main(["--methods", "constructive", "knn_mpcc", "--n-books", str(n), "--sizes", str(size),
                   "--theta-file", str(thetas), "--data-dir", str(data_dir), "--out", str(out),
                   "--pictures", "1"])  # fmt: skip
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert {(r["method"], r["data_size"]) for r in records} == {("constructive", 0), ("knn_mpcc", size)}
    for rec in records:
        assert rec["n_books"] == n and len(rec["theta"]) == 5 * n + 2
        inst = Instance.from_dict(rec["instance"])
        assert inst.shelf == shelf_for(n)
        np.testing.assert_allclose(rec["theta"], rows["theta"][rec["seed"]])  # the Θ file's row
        if rec["placement"] is not None:
            assert rec["verified_success"] == verify(inst, np.array(rec["placement"])).success
        if rec["method"] == "constructive":
            assert rec["verified_success"]
        elif rows["success"][rec["seed"]]:  # a training row: its own stored solution is the warm start
            assert rec["verified_success"], (n, rec["seed"])
    assert "verified success [95% CI]" in (out / "summary.md").read_text()
    assert (out / "success_vs_data.pdf").exists() and (out / "success_vs_data.png").exists()
