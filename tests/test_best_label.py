"""Labels from several starts (``--label best``): verified rows, the cheapest verified start wins,
resume, old specs untouched, bad input refused."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from bookplace.collect import GenerationConfig, generate
from bookplace.commands import train
from bookplace.policies.best_of import (
    START_NAMES,
    BestOfSettings,
    BestOfStarts,
    StartOutcome,
    pick_winner,
    start_policy,
)
from bookshelf_env import GeneratorConfig, sample_instance, verify
from learners.dataset import BEST_COLUMNS, COLUMNS, DatasetMismatchError, load
from solvers.result import SolveResult

TIE = BestOfSettings().tie_px2
# seeds where the manual-guess MPCC fails verify or loses to another start, and (N = 5, seed 4)
# where only the exact start's safety net, the constructive placement, verifies
CASES = {2: (4, 2), 3: (4, 4), 5: (3, 2)}  # N: (first seed, rows)


def best(n_books: int, **kw) -> GenerationConfig:
    first, n = CASES[n_books]
    base = dict(n=n, n_books=n_books, seed_start=first, label="best", shard_size=2, jobs=1, progress=False)
    return GenerationConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    out = {}
    for n_books in CASES:
        directory = tmp_path_factory.mktemp(f"best_n{n_books}")
        assert generate(best(n_books), directory)["complete"]
        out[n_books] = directory
    return out


@pytest.mark.parametrize("n_books", sorted(CASES))
def test_a_best_row_verifies_when_success_is_set(datasets, n_books):
    data = load(datasets[n_books], expect=best(n_books))
    assert data.starts == START_NAMES
    for i, seed in enumerate(data["seed"]):
        instance = sample_instance(np.random.default_rng(int(seed)), GeneratorConfig(n_books=n_books))
        np.testing.assert_allclose(data["theta"][i], instance.theta)
        if data["success"][i]:
            assert verify(instance, data["placement"][i]).success
            assert np.all(np.isfinite(data["x"][i]))  # also when the constructive placement won
        assert data["success"][i] == data["start_success"][i].any()


@pytest.mark.parametrize("n_books", sorted(CASES))
def test_the_winning_start_has_the_lowest_verified_objective(datasets, n_books):
    data = load(datasets[n_books])
    for i in range(len(data)):
        won = data.starts.index(str(data["label_start"][i]))
        objectives, ok = data["start_objective"][i], data["start_success"][i]
        assert data["objective"][i] == objectives[won]
        if ok.any():
            assert ok[won]
            assert objectives[won] <= objectives[ok].min() + TIE
            # a tie goes to the earliest start within TIE of the cheapest
            assert not np.any(objectives[ok][np.flatnonzero(ok) < won] <= objectives[ok].min() + TIE)
        assert data["solve_time"][i] >= data["start_time"][i].sum() * 0.99


def test_the_cases_cover_a_manual_loss_and_the_safety_net(datasets):
    rows = [load(datasets[n]) for n in CASES]
    starts = {str(s) for d in rows for s in d["label_start"]}
    assert "mpcc_manual" in starts and starts - {"mpcc_manual"}
    assert not all(d["start_success"][:, 0].all() for d in rows)
    assert any(d["start_fallback"][:, d.starts.index("exact_constructive")].any() for d in rows)


def test_shards_hold_plain_arrays_and_the_extra_columns(datasets):
    shard = sorted(Path(datasets[3]).glob("shard_*.npz"))[0]
    with np.load(shard, allow_pickle=False) as arrays:
        assert set(arrays.files) == set(COLUMNS) | set(BEST_COLUMNS)
        assert all(arrays[c].dtype.kind != "O" for c in arrays.files)
        assert arrays["start_success"].shape == (2, len(START_NAMES))


def test_a_stopped_best_run_resumes_with_the_same_rows(datasets, tmp_path):
    directory = tmp_path / "best"
    shutil.copytree(datasets[3], directory)
    second = sorted(directory.glob("shard_*.npz"))[1]
    second.unlink()
    Path(f"{second}.json").unlink()
    with pytest.raises(DatasetMismatchError, match="incomplete"):
        load(directory)
    summary = generate(best(3), directory)
    assert summary["rows_written"] == 2 and summary["complete"]
    a, b = load(directory), load(datasets[3])
    np.testing.assert_array_equal(a["seed"], b["seed"])
    np.testing.assert_array_equal(a["label_start"], b["label_start"])
    np.testing.assert_allclose(a["start_objective"], b["start_objective"], rtol=1e-6)


def test_best_and_mpcc_datasets_never_mix(datasets, tmp_path):
    with pytest.raises(DatasetMismatchError, match="label"):
        generate(best(3, label="mpcc"), datasets[3])
    mpcc = tmp_path / "mpcc"
    generate(GenerationConfig(n=2, shard_size=2, jobs=1, progress=False), mpcc)
    with pytest.raises(DatasetMismatchError, match="best"):
        generate(GenerationConfig(n=2, shard_size=2, jobs=1, progress=False, label="best"), mpcc)


def test_old_labels_keep_their_spec_and_columns(tmp_path):
    keys = {"format_version", "n_books", "label", "seed_start", "shard_size", "generator", "model",
            "grid", "mpcc", "pinned_qp", "verify"}  # fmt: skip
    assert set(GenerationConfig(label="mpcc").spec()) == keys
    assert set(GenerationConfig(label="miqp").spec()) == keys | {"miqp"}
    generate(GenerationConfig(n=2, shard_size=2, jobs=1, progress=False), tmp_path)
    with np.load(next(tmp_path.glob("shard_*.npz")), allow_pickle=False) as arrays:
        assert set(arrays.files) == set(COLUMNS)
    data = load(tmp_path, expect=GenerationConfig(n=2, shard_size=2))
    assert set(data.columns) == set(COLUMNS) and data.starts == ()
    meta = json.loads((tmp_path / "meta.json").read_text())
    assert "best" not in meta["spec"]


def test_pick_winner_rules():
    def outcome(success: bool, objective: float | None, found: bool = True) -> StartOutcome:
        placement = None if objective is None else np.zeros((4, 3))
        verdict = None if objective is None else type("V", (), {"success": success})()
        return StartOutcome("s", SolveResult(found, placement, objective, ""), verdict, 0.0)

    # verified beats cheaper unverified; the cheapest verified wins; within the tie the earlier one
    assert pick_winner([outcome(False, -9e3), outcome(True, -5e3), outcome(True, -6e3)]) == 2
    assert pick_winner([outcome(True, -5999.5), outcome(True, -6e3)], tie_px2=1.0) == 0
    assert pick_winner([outcome(True, -5999.5), outcome(True, -6e3)], tie_px2=0.0) == 1
    # nothing verified: the cheapest claimed one, else the cheapest with a placement, else the first
    assert pick_winner([outcome(False, -9e3, found=False), outcome(False, -5e3)]) == 1
    assert pick_winner([outcome(False, None), outcome(False, -5e3, found=False)]) == 1
    assert pick_winner([outcome(False, None), outcome(False, None)]) == 0
    with pytest.raises(ValueError, match="at least one"):
        pick_winner([])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(starts=()), "non-empty"),
        (dict(starts=["mpcc_manual"]), "tuple"),
        (dict(starts=("mpcc_zero",)), "unknown starts"),
        (dict(starts=("mpcc_manual", "mpcc_manual")), "repeat"),
        (dict(tie_px2=-1.0), "tie_px2"),
        (dict(tie_px2=float("nan")), "tie_px2"),
    ],
)
def test_bad_settings_are_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        BestOfSettings(**kwargs)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="unknown start"):
        start_policy("exact_manual")
    with pytest.raises(ValueError, match="n_books"):
        BestOfStarts(n_books=0)
    with pytest.raises(ValueError, match=r"label must be one of \('mpcc', 'miqp', 'best'\)"):
        GenerationConfig(label="bestest")


def test_the_cli_labels_best(tmp_path, capsys):
    out = tmp_path / "cli"
    assert train.main(["generate", "--label", "best", "--n", "1", "--jobs", "1", "--no-progress",
                       "--out", str(out)]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows_written"] == 1
    assert load(out).meta["spec"]["label"] == "best"
    assert train.main(["generate", "--label", "top", "--n", "1", "--out", str(out)]) == 2
    assert "label" in capsys.readouterr().err


@pytest.mark.slow
def test_the_ray_backend_writes_the_same_best_rows(datasets, tmp_path):
    pytest.importorskip("ray")
    generate(best(3, backend="ray", jobs=1), tmp_path / "ray")
    a, b = load(tmp_path / "ray"), load(datasets[3])
    np.testing.assert_array_equal(a["label_start"], b["label_start"])
    np.testing.assert_array_equal(a["start_success"], b["start_success"])
    np.testing.assert_allclose(a["objective"], b["objective"], rtol=1e-6)


def test_best_of_starts_is_a_method_whose_every_solver_gets_the_model():
    from bookplace import make_policy
    from bookplace.policies.composites import solver_leaves
    from bookplace.policies.registry import policy_spec

    assert policy_spec("best_of_starts").needs_before_scene
    leaves = solver_leaves(make_policy("best_of_starts", model="physical"))
    assert {type(leaf).__name__ for leaf in leaves} == {"MPCCSolver", "ExactResolver"}
    assert all(leaf.model_config.profile_name == "physical" for leaf in leaves)
