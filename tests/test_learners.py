import numpy as np
import pytest

from learners.base import ArrayData
from learners.knn import KNNConfig, KNNProposer


def _toy(n=60, seed=0, n_bits=130):
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=(n, 17)) * np.r_[np.tile([50, 30, 1, 20, 10], 3), 20, 10]
    binaries = rng.integers(0, 2, size=(n, n_bits))
    x = rng.normal(size=(n, 30))
    return ArrayData(theta=theta, x=x, binaries=binaries)


@pytest.mark.parametrize("scaling", ["standard", "raw"])
def test_knn_returns_a_training_points_own_solution_first(scaling):
    data = _toy()
    for target in ("x", "binaries"):
        knn = KNNProposer(KNNConfig(target=target, scaling=scaling)).fit(data)
        for i in (0, 17, 59):
            first = knn.propose(data.theta[i], 3)[0]
            np.testing.assert_array_equal(first, getattr(data, target)[i])


def test_knn_brute_force_and_kdtree_search_agree():
    data = _toy(n=300)
    brute = KNNProposer(KNNConfig(search="brute")).fit(data)
    tree = KNNProposer(KNNConfig(search="kdtree")).fit(data)
    rng = np.random.default_rng(3)
    for q in data.theta[:20] + rng.normal(0, 5.0, (20, 17)):
        for a, b in zip(brute.propose(q, 7), tree.propose(q, 7), strict=True):
            np.testing.assert_array_equal(a, b)


def test_knn_drops_duplicate_candidates():
    data = _toy()
    binaries = data.binaries.copy()
    binaries[1::2] = binaries[0::2]  # every strategy twice
    knn = KNNProposer(KNNConfig(target="binaries")).fit(ArrayData(data.theta, binaries=binaries))
    cands = knn.propose(data.theta[0], 10)
    assert len(cands) == 10
    assert len({c.tobytes() for c in cands}) == 10


def test_knn_round_trips_and_refuses_another_n(tmp_path):
    data = _toy()
    knn = KNNProposer(KNNConfig(target="binaries")).fit(data)
    knn.save(tmp_path / "knn")
    again = KNNProposer.load(tmp_path / "knn", n_books=3)
    for i in range(5):
        np.testing.assert_array_equal(again.propose(data.theta[i], 4), knn.propose(data.theta[i], 4))
    with pytest.raises(ValueError, match="N = 3"):
        KNNProposer.load(tmp_path / "knn", n_books=4)


def test_knn_rejects_bad_input():
    knn = KNNProposer()
    with pytest.raises(RuntimeError, match="not fitted"):
        knn.propose(np.zeros(17), 1)
    knn.fit(_toy())
    with pytest.raises(ValueError, match="17 entries"):
        knn.propose(np.zeros(12), 1)
    with pytest.raises(ValueError, match="NaN"):
        knn.propose(np.full(17, np.nan), 1)
    with pytest.raises(ValueError, match="theta"):
        KNNProposer().fit(ArrayData(theta=np.zeros(17)))


def test_coco_fits_a_tiny_dataset_perfectly(tmp_path):
    pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    data = _toy(n=40)
    strategies = data.binaries[:4]
    labels = np.arange(40) % 4
    tiny = ArrayData(theta=data.theta, binaries=strategies[labels])
    coco = CoCoProposer(
        CoCoConfig(hidden=128, epochs=150, val_fraction=0.0, batch_size=40, lr=1e-2, dropout=0.0)
    ).fit(tiny)
    assert coco.n_strategies == 4
    for i in range(40):
        np.testing.assert_array_equal(coco.propose(data.theta[i], 1)[0], strategies[labels[i]])
    top = coco.propose(data.theta[0], 10)
    assert len(top) == 4 and len({t.tobytes() for t in top}) == 4  # only 4 strategies exist
    coco.save(tmp_path / "coco")
    again = CoCoProposer.load(tmp_path / "coco", n_books=3)
    np.testing.assert_allclose(again.scores(data.theta[3]), coco.scores(data.theta[3]), rtol=1e-5, atol=1e-5)
    with pytest.raises(ValueError, match="not 'knn'|coco"):
        KNNProposer.load(tmp_path / "coco")


def _random_strategies(seed: int, n: int = 40):
    """A toy dataset and the same Θ with random 130-bit vectors (about one class per row)."""
    data = _toy(n=n)
    bits = np.random.default_rng(seed).integers(0, 2, (n, 130)).astype(np.int8)
    return data, ArrayData(theta=data.theta, binaries=bits)


def test_an_interrupted_coco_fit_resumes_to_the_same_network(tmp_path):
    pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    data, train = _random_strategies(seed=2)
    config = CoCoConfig(hidden=32, epochs=5, patience=50, batch_size=8)
    whole = CoCoProposer(config).fit(train)
    checkpoint = tmp_path / "coco.pt"
    part = CoCoProposer(config).fit(train, checkpoint=checkpoint, stop_after=2)
    assert len(part.history_) == 2 and checkpoint.exists()
    resumed = CoCoProposer(config).fit(train, checkpoint=checkpoint)
    assert [h["epoch"] for h in resumed.history_] == list(range(5))

    def losses(history):  # the epochs' wall clocks differ between runs, nothing else may
        return [{k: v for k, v in h.items() if k != "seconds"} for h in history]

    assert losses(resumed.history_) == losses(whole.history_)
    assert all(h["seconds"] > 0 for h in resumed.history_)
    np.testing.assert_array_equal(resumed.scores(data.theta[0]), whole.scores(data.theta[0]))
    with pytest.raises(ValueError, match="other data or settings"):
        CoCoProposer(CoCoConfig(hidden=32, epochs=6, patience=50, batch_size=8)).fit(
            train, checkpoint=checkpoint
        )


def test_coco_fit_to_saves_the_artifact_and_removes_its_checkpoint(tmp_path):
    pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    data = _toy(n=30)
    coco = CoCoProposer(CoCoConfig(hidden=16, epochs=2)).fit_to(tmp_path / "coco", data)
    assert not (tmp_path / "coco" / "checkpoint.pt").exists()
    again = CoCoProposer.load(tmp_path / "coco")
    np.testing.assert_array_equal(again.scores(data.theta[0]), coco.scores(data.theta[0]))


def test_a_budgeted_coco_fit_saves_an_unfinished_artifact_that_a_cache_finishes(tmp_path, monkeypatch):
    pytest.importorskip("torch")
    from bookplace.policies import registry
    from learners.coco import CoCoConfig, CoCoProposer

    data, train = _random_strategies(seed=3)
    config = CoCoConfig(hidden=16, epochs=4, patience=50, batch_size=8)
    whole = CoCoProposer(config).fit(train)
    folder = tmp_path / "coco"
    part = CoCoProposer(config).fit_to(folder, train, stop_after=1)
    assert not part.finished_ and (folder / "checkpoint.pt").exists()
    saved = CoCoProposer.load(folder)
    assert not saved.finished_ and len(saved.history_) == 1
    np.testing.assert_array_equal(saved.scores(data.theta[0]), part.scores(data.theta[0]))
    again = CoCoProposer(config).fit_to(folder, train, stop_after=0)  # the checkpoint as it stands
    assert len(again.history_) == 1 and not again.finished_
    np.testing.assert_array_equal(again.scores(data.theta[0]), part.scores(data.theta[0]))

    # the cache resumes an unfinished artifact when it has the data, and keeps it when it has none
    monkeypatch.setattr(registry, "make_learner", lambda name: CoCoProposer(config))
    assert not registry.fitted_learner("coco_miqp", None, folder).finished_
    done = registry.fitted_learner("coco_miqp", lambda: train, folder)
    assert done.finished_ and [h["epoch"] for h in done.history_] == list(range(4))
    assert not (folder / "checkpoint.pt").exists() and CoCoProposer.load(folder).finished_
    np.testing.assert_array_equal(done.scores(data.theta[0]), whole.scores(data.theta[0]))


def test_coco_numpy_inference_equals_the_torch_network_and_ranks_by_score():
    torch = pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    data = _toy(n=60)
    rng = np.random.default_rng(1)
    binaries = rng.integers(0, 2, (60, 130)).astype(np.int8)  # 60 distinct strategies
    coco = CoCoProposer(CoCoConfig(hidden=64, epochs=3, val_fraction=0.0)).fit(
        ArrayData(theta=data.theta, binaries=binaries)
    )
    for theta in data.theta[:5]:
        features = torch.as_tensor((theta - coco.mean_) / coco.std_, dtype=torch.float32)[None]
        with torch.no_grad():
            expected = coco.net_(features)[0].numpy()
        np.testing.assert_allclose(coco.scores(theta), expected, rtol=1e-4, atol=1e-5)
        scores = coco.scores(theta)
        order = np.argsort(-scores, kind="stable")[:10]
        proposed = coco.propose(theta, 10)
        for rank, i in enumerate(order):
            np.testing.assert_array_equal(proposed[rank], coco.strategies_[i])


def test_bc_fits_a_smooth_map_and_proposes_distinct_candidates(tmp_path):
    pytest.importorskip("torch")
    from learners.bc import BCConfig, BCProposer

    rng = np.random.default_rng(1)
    theta = rng.normal(size=(200, 17))
    x = theta[:, :5] @ rng.normal(size=(5, 8))  # linear in Θ: a net must get close
    bc = BCProposer(BCConfig(hidden=(64,), epochs=200, ensemble=2, lr=3e-3)).fit(ArrayData(theta, x=x))
    err = np.mean([np.abs(bc.predict(theta[i]) - x[i]).mean() for i in range(20)])
    assert err < 0.2 * np.abs(x).mean()
    cands = bc.propose(theta[0], 5)
    assert len(cands) == 5 and len({c.tobytes() for c in cands}) == 5
    bc.save(tmp_path / "bc")
    again = BCProposer.load(tmp_path / "bc", n_books=3)
    np.testing.assert_allclose(again.predict(theta[3]), bc.predict(theta[3]), rtol=1e-5, atol=1e-5)


def test_coco_strategies_can_group_the_bits_by_their_leading_groups():
    pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer, strategy_width

    assert strategy_width("modes", 3, 130) == 18 and strategy_width("modes_theta_a", 3, 130) == 66
    from solvers.model import BookshelfModel
    from solvers.relaxation import BinaryLayout

    n_bits_5 = BinaryLayout(BookshelfModel(5)).n_bits
    assert strategy_width("modes", 5, n_bits_5) == 28  # derived from N, not fixed at N = 3
    rng = np.random.default_rng(0)
    theta = rng.normal(size=(40, 17))
    bits = rng.integers(0, 2, size=(40, 130)).astype(np.int8)
    bits[:, :18] = bits[rng.integers(0, 3, size=40), :18]  # three distinct mode strategies
    data = ArrayData(theta, binaries=bits)
    whole = CoCoProposer(CoCoConfig(hidden=8, epochs=1)).fit(data)
    modes = CoCoProposer(CoCoConfig(hidden=8, epochs=1, strategy="modes")).fit(data)
    assert whole.n_strategies == 40 and modes.n_strategies == 3
    proposed = modes.propose(theta[0], 3)
    assert len({tuple(p[:18]) for p in proposed}) == 3 and all(p.shape == (130,) for p in proposed)
    with pytest.raises(ValueError, match="strategy"):
        CoCoConfig(strategy="cells")


def test_coco_nearest_proposes_each_classs_members_nearest_the_query(tmp_path):
    """propose_from="nearest": classes in score order, each its per_class rows nearest Θ (standardised),
    rows equal at the distinct_by width counted once; saved and loaded with the artifact."""
    pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    rng = np.random.default_rng(1)
    theta = rng.normal(size=(60, 17)) * 5.0
    bits = rng.integers(0, 2, size=(60, 130)).astype(np.int8)
    bits[:, :18] = bits[rng.integers(0, 4, size=60), :18]  # four mode classes
    bits[1] = bits[0]
    bits[1, 66:] = 1 - bits[0, 66:]  # row 1: row 0's modes, θ and a, other vertex cells
    theta[1] = theta[0] + 1e-3
    config = CoCoConfig(
        hidden=8,
        epochs=2,
        strategy="modes",
        propose_from="nearest",
        per_class=2,
        distinct_by="modes_theta_a",
        keep_x=True,
    )
    x = rng.normal(size=(60, 30))
    coco = CoCoProposer(config).fit(ArrayData(theta, x=x, binaries=bits))
    query = theta[0] + 0.01
    features = (theta - coco.mean_) / coco.std_
    dist = np.sum((features - (query - coco.mean_) / coco.std_) ** 2, axis=1)
    expected = []
    for cls in np.argsort(-coco.scores(query), kind="stable"):
        rows = [
            r for r in np.argsort(dist, kind="stable") if (bits[r, :18] == coco.strategies_[cls, :18]).all()
        ]
        if 0 in rows:  # row 1 is nearer; row 0, equal to it in the 66 pinned bits, never comes
            assert rows.index(1) < rows.index(0)
        expected += [r for r in rows if r != 0][:2]
    proposed = coco.propose(query, 8)
    assert len(proposed) == 8
    for got, row in zip(proposed, expected, strict=True):
        np.testing.assert_array_equal(got, bits[row])
    assert coco.propose_rows(query, 8) == expected  # the rows behind the vectors: their stored x
    np.testing.assert_array_equal(coco.member_x_, x)
    assert len(coco.propose(query, 100)) == 4 * 2  # per_class from each of the four classes, no more
    coco.save(tmp_path / "coco")
    again = CoCoProposer.load(tmp_path / "coco")
    for got, want in zip(again.propose(query, 8), proposed, strict=True):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(again.member_x_, x)
    first = CoCoProposer(CoCoConfig(hidden=8, epochs=2, strategy="modes")).fit(
        ArrayData(theta, binaries=bits)
    )
    assert len(first.propose(query, 100)) == 4  # "first": one vector per class
    with pytest.raises(ValueError, match="propose_from"):
        CoCoConfig(propose_from="random")
    with pytest.raises(ValueError, match="per_class"):
        CoCoConfig(per_class=0)
    with pytest.raises(ValueError, match="keep_x"):
        CoCoConfig(keep_x=True)  # stored solutions belong to "nearest" members
    with pytest.raises(ValueError, match="propose_rows"):
        first.propose_rows(query, 3)


def test_coco_with_proposal_equals_a_fit_with_those_settings():
    """Proposal settings do not change training: the same network, members from the same data."""
    pytest.importorskip("torch")
    from learners.coco import CoCoConfig, CoCoProposer

    data = _toy(n=40, seed=4)
    bits = data.binaries.copy()
    bits[:, :18] = bits[np.arange(40) % 3, :18]
    data = ArrayData(data.theta, x=data.x, binaries=bits)
    base = CoCoConfig(hidden=16, epochs=3, strategy="modes")
    first = CoCoProposer(base).fit(data)
    nearest = dict(propose_from="nearest", distinct_by="modes_theta_a", keep_x=True)
    fitted = CoCoProposer(CoCoConfig(**{**base.__dict__, **nearest})).fit(data)
    adopted = first.with_proposal(data, **nearest)
    assert adopted.config == fitted.config
    for q in data.theta[:5] + 0.3:
        np.testing.assert_array_equal(adopted.scores(q), fitted.scores(q))
        assert adopted.propose_rows(q, 3) == fitted.propose_rows(q, 3)
    with pytest.raises(ValueError, match="proposal settings only"):
        first.with_proposal(data, hidden=8)
    with pytest.raises(ValueError, match="trained on"):
        first.with_proposal(_toy(n=40, seed=5), **nearest)
