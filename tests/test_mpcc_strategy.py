"""Issue 15: named MPCC strategies, the Uno → IPOPT cascade, fast residuals, primal-dual starts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bookplace import make_policy
from bookplace.collect import GenerationConfig, generate
from bookplace.policies.composites import Cascade
from bookplace.policies.mpcc_strategies import MPCC_STRATEGIES, mpcc_solver
from bookshelf_env import TEST_SEED_OFFSET, sample_instance, verify
from learners.base import ArrayData
from learners.dataset import COLUMNS, FORMAT_VERSION, DatasetMismatchError, load
from learners.knn import KNNConfig, KNNProposer
from solvers.mpcc import MPCCSettings, MPCCSolver
from solvers.result import SolveResult
from tests.scenes import easy_instance


@pytest.fixture(scope="module")
def ipopt() -> MPCCSolver:
    return MPCCSolver()


def _instance(i: int = 0):
    return sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i))


# ---- the strategy setting ----
def test_unknown_strategy_is_refused_with_the_known_names():
    with pytest.raises(ValueError, match="uno_then_ipopt"):
        mpcc_solver("fastest")
    with pytest.raises(ValueError, match="unknown MPCC strategy"):
        make_policy("mpcc_manual", mpcc_strategy="knitro")


def test_evaluate_flag_is_validated_and_recorded(tmp_path):
    from bookplace.commands.evaluate import parse_args
    from bookplace.evaluation import EvalConfig as Args
    from bookplace.evaluation import record

    with pytest.raises(ValueError, match="unknown MPCC strategy"):
        Args(mpcc_strategy="nope")
    args = parse_args(["--mpcc-strategy", "uno_then_ipopt", "--methods", "mpcc_zero", "--out", str(tmp_path)])
    assert args.mpcc_strategy == "uno_then_ipopt"
    inst = easy_instance()
    res = make_policy("mpcc_zero", mpcc_strategy=args.mpcc_strategy).solve(inst)
    rec = record("mpcc_zero", 0, 1, inst, res, "Uno+IPOPT")
    assert rec["mpcc_strategy"] == "uno_then_ipopt"
    assert set(rec["time_split_s"]) == {"proposal", "solve", "backend", "verify"}


def test_paper_rows_keep_ipopt_and_every_strategy_is_recorded():
    inst = easy_instance()
    for name in ("mpcc_zero", "knn_mpcc"):
        kw = {"learner": KNNProposer().fit(_tiny_data())} if name == "knn_mpcc" else {}
        assert make_policy(name, **kw).solver.name == "ipopt"
    for strategy in MPCC_STRATEGIES:
        res = make_policy("mpcc_zero", mpcc_strategy=strategy).solve(inst)
        assert res.extras["mpcc_strategy"] == strategy
        assert res.extras["backend"] in ("ipopt", "uno")


def test_our_methods_default_to_the_measured_fast_strategies():
    assert make_policy("mpcc_constructive").solver.name == "uno_then_ipopt_capped"
    learner = KNNProposer(KNNConfig(duals=True)).fit(_tiny_data())
    assert make_policy("knn_mpcc_fast", learner=learner).solver.name == "uno_rounds_then_ipopt_capped"


def test_uno_plugin_is_quiet_and_solves_an_easy_scene(capfd):
    res = MPCCSolver(MPCCSettings(plugin="uno")).solve(easy_instance(), "theta")
    assert res.found and res.extras["backend"] == "uno" and verify(easy_instance(), res.placement).success
    assert "Uno" not in capfd.readouterr().out


# ---- the cascade ----
class Scripted:
    """A fake leaf: returns the given placement (None: nothing found) and counts its calls."""

    def __init__(self, placement, found=True, status="scripted"):
        self.placement, self.found, self.status, self.calls = placement, found, status, []

    def solve(self, instance, guess, trial=1):
        self.calls.append((guess, trial))
        return SolveResult(
            self.found, self.placement, 0.0 if self.placement is not None else None, self.status,
            trials=trial, wall_time=0.001, solver_time=0.0005,
        )  # fmt: skip


def test_cascade_falls_back_when_verify_rejects_the_first_point():
    inst = easy_instance()
    good = np.vstack([inst.stored_poses, [60.0, inst.in_hand.height / 2, 0.0]])
    assert verify(inst, good).success
    bad = np.vstack([inst.stored_poses, inst.stored_poses[:1]])  # in-hand book inside a stored one
    first, second = Scripted(bad, found=True), Scripted(good)
    out = Cascade([first, second], name="t").solve(inst, "g", trial=2)
    assert first.calls == [("g", 2)] and second.calls == [("g", 2)]  # the same guess, one candidate
    assert out.placement is good and out.trials == 2 and out.extras["attempts"] == 2
    assert out.extras["attempt_statuses"] == ["scripted", "scripted"] and out.extras["mpcc_strategy"] == "t"
    assert out.wall_time >= 0.002 and out.solver_time == pytest.approx(0.001)
    # an accepted first point stops the cascade and says it was verified
    first, second = Scripted(good), Scripted(bad)
    out = Cascade([first, second]).solve(inst, "g")
    assert not second.calls and out.extras["verify_success"] is True and out.extras["attempts"] == 1
    # reject="status": a claimed point is kept without verify, an unclaimed one falls back
    first, second = Scripted(bad, found=True), Scripted(good)
    assert Cascade([first, second], reject="status").solve(inst, "g").placement is bad and not second.calls
    first = Scripted(None, found=False)
    assert Cascade([first, second], reject="status").solve(inst, "g").placement is good


class Proposer:
    """Three named candidates, best first."""

    def propose(self, theta, k):
        return ["a", "b", "c"][:k]


def _scene():
    """An easy instance, a placement verify accepts and one it rejects (two books overlap)."""
    inst = easy_instance()
    good = np.vstack([inst.stored_poses, [60.0, inst.in_hand.height / 2, 0.0]])
    bad = np.vstack([inst.stored_poses, inst.stored_poses[:1]])
    return inst, good, bad


def test_solver_policy_counts_candidates_not_attempts():
    from bookplace import SolverPolicy

    inst, good, bad = _scene()
    first, second = Scripted(bad), Scripted(good)
    res = SolverPolicy(Cascade([first, second]), proposer=Proposer(), k=3).solve(inst)
    assert res.trials == 1 and res.placement is good and len(first.calls) == 1  # stopped at candidate 1
    assert res.extras["time_split"]["verify"] > 0


def test_rounds_try_every_candidate_with_the_first_solver_before_the_second():
    from bookplace import SolverPolicy

    inst, good, bad = _scene()
    first, second = Scripted(bad), Scripted(good)
    res = SolverPolicy(first, proposer=Proposer(), k=3, then=(second,), stop_on="verify").solve(inst)
    assert [g for g, _ in first.calls] == ["a", "b", "c"] and second.calls == [("a", 4)]
    assert res.placement is good and res.trials == 4 and res.extras["round"] == 2
    # the named strategy builds exactly that: Uno over the top k, then (capped) IPOPT
    policy = make_policy("knn_mpcc_fast", learner=KNNProposer(KNNConfig(duals=True)).fit(_tiny_data()))
    assert (
        policy.solver.leaves[0].settings.plugin == "uno"
        and policy.then[0].leaves[0].settings.plugin == "ipopt"
    )
    assert policy.then[0].leaves[0].settings.max_iter < 1000 and policy.solver.name.startswith("uno_rounds")


def test_real_cascade_runs_ipopt_from_the_same_guess_when_uno_is_rejected():
    """On a real instance where Uno's point fails verify, IPOPT is called from the same guess."""
    solver = mpcc_solver("uno_then_ipopt")
    uno, ip = solver.leaves
    for i in range(40):
        inst = _instance(i)
        first = uno.solve(inst, "manual")
        if first.placement is None or not verify(inst, first.placement).success:
            out = solver.solve(inst, "manual")
            alone = ip.solve(inst, "manual")
            assert out.extras["attempts"] == 2 and out.extras["backend"] == "ipopt"
            assert out.found == alone.found and np.array_equal(out.x, alone.x)  # IPOPT from the guess
            return
    pytest.skip("Uno's point verified on all 40 instances")


# ---- trimmed Python ----
def test_fast_residuals_equal_max_violation(ipopt):
    for i in range(4):
        inst = _instance(i)
        res = ipopt.solve(inst, "manual")
        model = ipopt.model_for(inst)
        for x in (res.x, res.x + 0.3, np.zeros_like(res.x)):
            for rounded in (True, False):
                slow = model.max_violation(x, inst.theta, round_binaries=rounded)
                fast = model.residuals(x, inst.theta, round_binaries=rounded)
                assert slow.keys() == fast.keys()
                for key in slow:
                    assert fast[key] == pytest.approx(slow[key], abs=1e-9), key


def test_mpcc_takes_a_mapping_with_multipliers(ipopt):
    inst = _instance(1)
    res = ipopt.solve(inst, "manual")
    guess = {"x": res.x, "lam_x": res.extras["lam_x"], "lam_g": res.extras["lam_g"]}
    again = ipopt.solve(inst, guess)
    assert again.found and again.iterations <= res.iterations
    primal = ipopt.solve(inst, {"x": res.x})  # no multipliers: a primal start
    assert primal.x is not None
    with pytest.raises(ValueError, match="differently built"):
        ipopt.solve(inst, {**guess, "lam_g": guess["lam_g"][:-1]})
    with pytest.raises(ValueError, match="needs 'x'"):
        ipopt.solve(inst, {"lam_x": guess["lam_x"]})


# ---- dataset format 2 and primal-dual starts ----
def _tiny_data() -> ArrayData:
    rng = np.random.default_rng(0)
    theta = np.stack([_instance(i).theta for i in range(5)])
    return ArrayData(
        theta=theta, x=rng.normal(size=(5, 92)), lam_x=rng.normal(size=(5, 92)), lam_g=rng.normal(size=(5, 7))
    )


def test_knn_with_duals_proposes_x_and_multipliers(tmp_path):
    data = _tiny_data()
    knn = KNNProposer(KNNConfig(duals=True)).fit(data)
    (top,) = knn.propose(data.theta[2], 1)
    assert np.array_equal(top["x"], data.x[2]) and np.array_equal(top["lam_g"], data.lam_g[2])
    knn.save(tmp_path / "k")
    again = KNNProposer.load(tmp_path / "k")
    assert np.array_equal(again.propose(data.theta[2], 1)[0]["lam_x"], data.lam_x[2])
    with pytest.raises(ValueError, match="lam_x and lam_g"):
        KNNProposer(KNNConfig(duals=True)).fit(ArrayData(theta=data.theta, x=data.x))


def test_dataset_stores_multipliers_and_refuses_old_format(tmp_path):
    cfg = GenerationConfig(n=2, shard_size=2, jobs=1, progress=False)
    generate(cfg, tmp_path)
    data = load(tmp_path)
    assert {"lam_x", "lam_g"} <= set(COLUMNS) and FORMAT_VERSION == 2
    assert data["lam_x"].shape == data["x"].shape and data["lam_g"].shape[0] == 2
    ok = data["success"]
    assert np.all(np.isfinite(data["lam_g"][ok]))
    meta = json.loads((tmp_path / "meta.json").read_text())
    meta["spec"]["format_version"] = 1
    (tmp_path / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DatasetMismatchError, match=r"python train.py generate"):
        load(tmp_path)
    with pytest.raises(DatasetMismatchError, match="format version 1"):
        generate(cfg, tmp_path)
