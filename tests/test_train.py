import json

import pytest

from bookplace.commands import train
from learners.knn import KNNProposer


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A four-row dataset of this test's own: the commands' default --data is never read."""
    data = tmp_path_factory.mktemp("train") / "data"
    assert train.main(["generate", "--n", "4", "--shard-size", "2", "--jobs", "1", "--no-progress",
                       "--out", str(data)]) == 0  # fmt: skip
    return data


def test_fit_writes_an_artifact_that_loads_and_refuses_another_n(tmp_path, data):
    out = tmp_path / "knn"
    assert train.main(["fit", "--learner", "knn", "--data", str(data), "--out", str(out)]) == 0
    rows = json.loads((out / "fit_args.json").read_text())["rows"]
    knn = KNNProposer.load(out, n_books=3)
    assert knn.data_size == rows >= 1
    theta = knn.tree_.data[0] * knn.scale_
    assert knn.propose(theta, 1)[0].shape == (92,)
    with pytest.raises(ValueError, match="N = 3"):
        KNNProposer.load(out, n_books=4)


def test_fit_refuses_bad_arguments_with_a_message(tmp_path, capsys, data):
    assert train.main(["fit", "--learner", "svm"]) == 2
    assert "--learner" in capsys.readouterr().err
    assert train.main(["fit", "--learner", "knn", "--epochs-this-call", "2"]) == 2
    assert "--epochs-this-call needs --learner coco" in capsys.readouterr().err
    empty = ["--learner", "coco", "--epochs-this-call", "0", "--data", str(data), "--out",
             str(tmp_path / "none")]  # fmt: skip
    assert train.main(["fit", *empty]) == 2
    assert "holds none" in capsys.readouterr().err


def test_the_ray_backend_without_ray_is_a_message_not_a_traceback(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    argv = ["generate", "--n", "2", "--shard-size", "2", "--backend", "ray", "--no-progress", "--out",
            str(tmp_path / "d")]  # fmt: skip
    assert train.main(argv) == 2
    assert "pip install 'bookplace[cluster]'" in capsys.readouterr().err


def test_fit_names_its_default_out_by_learner_kind_and_n_and_bc_fits_the_methods_ensemble(
    tmp_path, monkeypatch, capsys
):
    """Without --out a knn fit and a bc fit land in their own folders (a bc fit no longer overwrites
    the knn artifact), and the bc artifact is the 3-member ensemble bc_mpcc and bc_direct use."""
    from bookplace import learner_artifact

    pytest.importorskip("torch")
    import dataclasses

    from learners import bc as bc_module

    real = bc_module.BCProposer.__init__

    def small(self, config=None):  # a few epochs of a small network: this test is about names and members
        real(self, dataclasses.replace(config or bc_module.BCConfig(), epochs=2, hidden=(8,)))

    monkeypatch.setattr(bc_module.BCProposer, "__init__", small)
    monkeypatch.chdir(tmp_path)
    assert train.main(["generate", "--n", "4", "--n-books", "2", "--shard-size", "2", "--jobs", "1",
                       "--no-progress", "--out", "data"]) == 0  # fmt: skip
    assert train.main(["fit", "--learner", "knn", "--data", "data"]) == 0
    assert train.main(["fit", "--learner", "knn", "--target", "binaries", "--data", "data"]) == 0
    assert train.main(["fit", "--learner", "bc", "--data", "data"]) == 0
    assert "bc (3-member ensemble)" in capsys.readouterr().out
    learners = tmp_path / "runs" / "learners"
    assert sorted(p.name for p in learners.iterdir()) == ["bc_n2", "knn_binaries_n2", "knn_n2"]
    assert learner_artifact("knn_mpcc", learners / "knn_n2", n_books=2).config.target == "x"
    assert learner_artifact("knn_miqp", learners / "knn_binaries_n2", n_books=2).config.target == "binaries"
    bc = learner_artifact("bc_mpcc", learners / "bc_n2", n_books=2)
    assert bc.config.ensemble == 3 == learner_artifact("bc_mpcc", learners / "bc_n2", 2).config.ensemble
    from bookplace.policies.registry import make_learner

    assert make_learner("bc_mpcc").config.ensemble == bc.config.ensemble  # the method's own
