"""The composition layer: policies by name, by import path in worker processes, and their refusals."""

import json

import numpy as np
import pytest

import bookplace.evaluation as evaluation
from bookplace import (
    SolverPolicy,
    available_policies,
    describe_policies,
    make_policy,
    policy_spec,
    register_policy,
)
from bookplace.commands import evaluate
from bookshelf_env import TEST_SEED_OFFSET, Instance, sample_instance, verify
from solvers.result import SolveResult

FAST_NO_DATA = ["constructive", "mpcc_zero", "mpcc_manual", "mpcc_constructive"]
SLOWER = {"mpcc_zero": "25 s: IPOPT from zero", "mpcc_manual": "12 s"}  # run in the slow stage
SLOW_NO_DATA = [
    "admm", "admm_strict", "admm_finish", "best_of_starts", "bonmin", "miqp_full", "miqp_full_exact"
]  # fmt: skip


def _records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _same_as_evaluate(name, tmp_path, offsets=range(5)):
    """make_policy(name) on seeded test instances gives the records evaluate.py writes."""
    for i in offsets:
        evaluate.main(["--methods", name, "--seed", str(i), "--n-test", "1", "--out", str(tmp_path),
                       "--pictures", "0"])  # fmt: skip
    by_seed = {r["seed"]: r for r in _records(tmp_path / "results.jsonl")}
    policy = make_policy(name)
    for i in offsets:
        seed = TEST_SEED_OFFSET + i
        inst = sample_instance(np.random.default_rng(seed))
        result = policy.solve(inst)
        rec = by_seed[seed]
        ok = result.placement is not None and verify(inst, result.placement).success
        assert ok == rec["verified_success"], (name, seed)
        assert result.found == rec["solver_success"], (name, seed)
        if result.placement is None:
            assert rec["placement"] is None
        else:
            # the same rectangles: positions equal, angles equal modulo π (a lying book's r00 ≈ 0 can
            # come out ±1e-12 between two solves, flipping atan2 between +π/2 and −π/2)
            got, want = np.asarray(result.placement), np.asarray(rec["placement"])
            np.testing.assert_allclose(got[:, :2], want[:, :2], atol=1e-6)
            turn = (got[:, 2] - want[:, 2] + np.pi / 2) % np.pi - np.pi / 2
            np.testing.assert_allclose(turn, 0.0, atol=1e-6)


def test_every_builtin_is_listed_with_what_it_needs():
    from bookplace.policies.builtins import BUILTINS

    names = available_policies()
    # every built-in policy that needs no training data is compared with evaluate.py below
    builtin = [entry["name"] for entry in BUILTINS]
    assert {n for n in builtin if not policy_spec(n).needs_data} == set(FAST_NO_DATA + SLOW_NO_DATA)
    assert {"knn_mpcc", "knn_miqp", "coco_miqp", "bc_mpcc"} <= set(names)
    table = describe_policies()
    for name in builtin:
        assert policy_spec(name).description and f"`{name}`" in table
    assert policy_spec("knn_mpcc").needs_data and not policy_spec("mpcc_constructive").needs_data
    assert policy_spec("mpcc_manual").needs_before_scene and not policy_spec("mpcc_zero").needs_before_scene
    assert policy_spec("knn_mpcc").paper[1000][0] == "99.40%"  # the paper's Table I sits by the entry


@pytest.mark.parametrize(
    "name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOWER else n for n in FAST_NO_DATA]
)
def test_a_policy_by_name_gives_what_evaluate_gives(name, tmp_path):
    _same_as_evaluate(name, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", SLOW_NO_DATA)
def test_a_slow_policy_by_name_gives_what_evaluate_gives(name, tmp_path):
    # a time-limited answer is reproducible where the solver finishes well within its limit: SCIP
    # (60 s) takes about a second on offsets 1 and 3; Bonmin (its own 7 s of a 10 s limit) took 2.7 s
    # on 6 (claimed, rejected by verify) and 0.1 s on 8, but 3.5-6.2 s on 0 and 4, where one CI run
    # lost offset 4 to the limit (2026-12-23). Where a limit cuts the search off, the incumbent
    # depends on the machine's speed
    offsets = {"miqp_full": (1, 3), "miqp_full_exact": (1, 3), "bonmin": (6, 8)}.get(name, range(5))
    _same_as_evaluate(name, tmp_path, offsets=offsets)


def test_unknown_names_and_missing_data_are_refused_clearly():
    with pytest.raises(ValueError, match="available"):
        make_policy("nope")
    with pytest.raises(ValueError, match="data-driven"):
        make_policy("knn_mpcc")
    with pytest.raises(ValueError, match="options"):
        make_policy("mpcc_zero", k=3)
    with pytest.raises(ValueError, match="import path"):
        register_policy("bad_path", "not a path")
    with pytest.raises(ValueError, match="lowercase"):
        register_policy("Bad-Name", "bookplace.policies.pipelines:constructive")


def test_a_data_driven_policy_is_built_from_data_or_a_fitted_learner():
    from learners.base import ArrayData
    from learners.knn import KNNConfig, KNNProposer
    from solvers.mpcc import MPCCSolver

    insts = [sample_instance(np.random.default_rng(s)) for s in range(3)]
    solved = [MPCCSolver().solve(i, "manual") for i in insts]
    data = ArrayData(np.array([i.theta for i in insts]), x=np.array([r.x for r in solved]))
    target = sample_instance(np.random.default_rng(TEST_SEED_OFFSET))
    from_data = make_policy("knn_mpcc", data=data, k=2)
    from_learner = make_policy("knn_mpcc", learner=KNNProposer(KNNConfig(target="x")).fit(data), k=2)
    a, b = from_data.solve(target), from_learner.solve(target)
    assert 1 <= a.trials <= 2 and a.trials == b.trials and a.found == b.found
    if a.placement is not None:
        np.testing.assert_allclose(a.placement, b.placement)


def test_a_before_scene_policy_refuses_an_observation_only_call():
    policy = make_policy("mpcc_manual")
    assert policy.needs_before_scene
    inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET))
    with pytest.raises(ValueError, match="before-scene"):
        policy.solve(Instance.from_theta(inst.theta, inst.shelf))
    with pytest.raises(ValueError, match="before-scene"):
        policy.predict(inst.theta)
    assert not make_policy("mpcc_constructive").needs_before_scene


def test_a_policy_registered_by_import_path_runs_in_worker_processes(tmp_path):
    register_policy(
        "gaps_by_path",
        "examples.plug_in_proposer:gap_mpcc",
        description="test entry",
        solver="IPOPT",
        overwrite=True,
    )
    evaluate.main(["--methods", "gaps_by_path", "--n-test", "4", "--jobs", "2", "--out", str(tmp_path),
                   "--pictures", "0"])  # fmt: skip
    records = _records(tmp_path / "results.jsonl")
    assert len(records) == 4 and {r["method"] for r in records} == {"gaps_by_path"}
    for rec in records:
        inst = Instance.from_dict(rec["instance"])
        if rec["placement"] is not None:
            assert rec["verified_success"] == verify(inst, np.array(rec["placement"])).success


def test_a_closure_registration_is_refused_for_worker_processes(tmp_path):
    register_policy(
        "closure_policy",
        lambda *, n_books, data, learner: make_policy("constructive", n_books=n_books),
        overwrite=True,
    )
    assert not policy_spec("closure_policy").portable
    with pytest.raises(ValueError, match="import path"):
        evaluation.run(evaluation.EvalConfig(methods=("closure_policy",), n_test=1, jobs=2, out=tmp_path))
    evaluate.main(["--methods", "closure_policy", "--n-test", "1", "--out", str(tmp_path), "--pictures", "0"])
    assert _records(tmp_path / "results.jsonl")[0]["verified_success"]


def test_policies_are_made_for_other_shelf_sizes():
    for n in (2, 5):
        policy = make_policy("mpcc_constructive", n_books=n)
        inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET + 7), _config(n))
        assert policy.shelf == inst.shelf
        action, _ = policy.predict(inst.theta.astype(np.float32))
        assert action.shape == ((n + 1) * 3,)


def _config(n):
    from bookshelf_env import GeneratorConfig

    return GeneratorConfig(n_books=n)


def test_solve_result_fields_after_status_are_keyword_only():
    with pytest.raises(TypeError):
        SolveResult(True, None, None, "ok", 1)
    assert SolveResult(True, None, None, "ok", trials=2).trials == 2


def test_backend_failures_are_the_projects_own_error():
    from solvers.pinned_qp import PinnedQP, PinnedQPSettings
    from solvers.result import SolverError

    inst = sample_instance(np.random.default_rng(3))
    qp = PinnedQP(PinnedQPSettings(backend_options={"no_such_setting": 1}))
    bits = np.zeros(qp.binary_layout(inst).n_bits, dtype=int)
    for b in range(inst.n_books + 1):  # one valid mode per book: upright
        lay = qp.binary_layout(inst).model.layout
        bits[lay.z(b, "UP") - lay.z_start] = 1
    with pytest.raises(SolverError, match="PIQP"):
        qp.solve(inst, bits)


def test_solver_policy_counts_candidates_and_the_papers_claim():
    class Scripted:
        def solve(self, instance, guess, trial=1):
            return SolveResult(guess == "claims", None, None, guess, trials=trial)

    class Three:
        def propose(self, theta, k):
            return ["claims", "nothing", "nothing"][:k]

    inst = sample_instance(np.random.default_rng(0))
    paper = SolverPolicy(Scripted(), proposer=Three(), k=3).solve(inst)  # the paper's rule by default
    assert paper.trials == 1 and paper.found and paper.extras["stop_on"] == "solver"
    result = SolverPolicy(Scripted(), proposer=Three(), k=3, stop_on="verify").solve(inst)
    assert result.trials == 3 and not result.found  # nothing verifies: the last candidate is returned
    assert result.extras["any_claimed"]  # but the first one's solver claimed success


@pytest.fixture(scope="module")
def library():
    """MPCC labels of 30 training seeds: Θ, x and the 130-bit vectors of the solved ones."""
    from learners.base import ArrayData
    from solvers.mpcc import MPCCSolver
    from solvers.pinned_qp import PinnedQP

    mpcc, qp = MPCCSolver(), PinnedQP()
    theta, xs, bits = [], [], []
    for seed in range(30):
        inst = sample_instance(np.random.default_rng(seed))
        r = mpcc.solve(inst, "manual")
        if r.placement is not None and verify(inst, r.placement).success:
            theta.append(inst.theta)
            xs.append(r.x)
            bits.append(qp.binary_layout(inst).encode(r.x))
    return ArrayData(np.array(theta), x=np.array(xs), binaries=np.array(bits))


@pytest.mark.parametrize(
    "name",
    ["knn_exact", "knn_exact_cheapest", "knn_exact_diverse", "knn_exact_diverse_ranked", "knn_miqp_exact",
     "coco_miqp_exact"],
)  # fmt: skip
def test_the_exact_routes_end_in_verified_placements(name, library):
    """Learner → (pinned QP →) exact re-solve: success without the fallback on most, with it on all."""
    from bookplace import fitted_learner

    tests = [sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i)) for i in range(8)]
    learner = fitted_learner(name, library)  # fitted once (CoCo's training is the slow part)
    bare = make_policy(name, learner=learner, fallback=False)
    with_fallback = make_policy(name, learner=learner)
    bare_ok = 0
    for inst in tests:
        r = bare.solve(inst)
        bare_ok += r.placement is not None and verify(inst, r.placement).success
        f = with_fallback.solve(inst)
        assert verify(inst, f.placement).success
        if f.extras["fallback_used"]:  # then the answer is the constructive placement's
            assert f.status in ("gap", "all upright")
    assert bare_ok >= 6  # the re-solved candidates themselves verify, not just the fallback


def test_the_pinned_qp_then_exact_resolve_chain_verifies_on_seeded_instances(library):
    """No fallback, no learner: each instance's own verified label's bits → pinned QP (cells free) →
    exact re-solve → verify."""
    from bookplace.policies.composites import Chained
    from solvers.exact import ExactResolver
    from solvers.mpcc import MPCCSolver
    from solvers.pinned_qp import PinnedQP, PinnedQPSettings

    chain = Chained(PinnedQP(PinnedQPSettings(pinned=("modes", "theta", "a"))), ExactResolver())
    mpcc, layout = MPCCSolver(), PinnedQP().binary_layout(sample_instance(np.random.default_rng(0)))
    verified = tried = 0
    for i in range(12):
        inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i))
        label = mpcc.solve(inst, "manual")
        if label.placement is None or not verify(inst, label.placement).success:
            continue
        tried += 1
        r = chain.solve(inst, layout.encode(label.x))
        verified += r.found and verify(inst, r.placement).success
    assert tried >= 6 and verified >= tried - 1


def test_coco_members_with_solutions_orders_bits_then_stored_solutions_and_dispatches_by_kind():
    """coco_miqp_exact's candidates: the first rows' bits, the first rows' stored x, the other rows'
    bits; a binary vector goes to the pinned-QP chain, a stored solution to the exact re-solve."""
    from bookplace.policies.composites import BitsOrSolution, MembersWithSolutions, StoredSolution

    class Rows:  # a fitted CoCo learner's member interface
        member_bits_ = np.arange(10)[:, None] * np.ones((1, 4), dtype=np.int8)
        member_x_ = np.arange(10)[:, None] * np.ones((1, 6)) + 0.5

        def propose_rows(self, theta, k):
            return [7, 2, 9, 4, 1, 0, 3][:k]

    cands = MembersWithSolutions(Rows(), head_bits=2, n_solutions=3).propose(np.zeros(17), 6)
    kinds = ["x" if isinstance(c, StoredSolution) else "bits" for c in cands]
    assert kinds == ["bits", "bits", "x", "x", "x", "bits"]
    assert [int(c.x[0] if isinstance(c, StoredSolution) else c[0]) for c in cands] == [7, 2, 7, 2, 9, 9]

    class Tag:
        def __init__(self, name):
            self.name = name

        def solve(self, instance, guess, trial=1):
            return SolveResult(True, None, None, self.name, trials=trial, x=np.asarray(guess, dtype=float))

    solver = BitsOrSolution(Tag("bits"), Tag("exact"))
    inst = sample_instance(np.random.default_rng(0))
    assert [solver.solve(inst, c).status for c in cands] == [
        "bits" if k == "bits" else "exact" for k in kinds
    ]
    np.testing.assert_array_equal(solver.solve(inst, cands[2]).x, Rows.member_x_[7])
    with pytest.raises(ValueError, match="keep_x"):
        MembersWithSolutions(object())


def test_rank_first_verifies_the_cheapest_of_the_first_candidates_first():
    class Scripted:  # candidate = (objective, verifies?)
        def solve(self, instance, guess, trial=1):
            objective, good = guess
            placement = instance.before_placement if good else np.zeros((instance.n_books + 1, 3))
            return SolveResult(True, placement, objective, "ok", trials=trial, x=np.array([objective]))

    class Four:
        def propose(self, theta, k):
            return [(-5.0, True), (-9.0, True), (-7.0, False), (-100.0, True)][:k]

    inst = sample_instance(np.random.default_rng(0))
    plain = SolverPolicy(Scripted(), proposer=Four(), k=4).solve(inst)
    ranked = SolverPolicy(Scripted(), proposer=Four(), k=4, rank_first=3).solve(inst)
    assert plain.objective == -5.0 and plain.trials == 1  # rank order: the first that verifies
    assert ranked.objective == -9.0 and ranked.trials == 3  # the cheapest verified of the first 3
    with pytest.raises(ValueError, match="rank_first"):
        SolverPolicy(Scripted(), rank_first=0)


@pytest.mark.parametrize("n", [2, 5])
def test_predict_from_theta_alone_derives_the_shelf_from_n(n):
    """A SolverPolicy built without a shelf rebuilds each observation on the env's shelf for its N."""
    from bookshelf_env import GeneratorConfig
    from solvers.constructive import ConstructiveProposer
    from solvers.mpcc import MPCCSolver

    inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET + 3), GeneratorConfig(n_books=n))
    policy = SolverPolicy(MPCCSolver(), proposer=ConstructiveProposer(inst.shelf), k=1)
    action, _ = policy.predict(inst.theta)
    from bookshelf_env import action_to_placement

    placement = action_to_placement(action, inst.shelf, n)
    reference = policy.solve(inst)
    np.testing.assert_allclose(placement, np.clip(reference.placement, -1e9, 1e9), atol=1e-6)


def test_fallback_stages_run_in_order_and_only_the_last_counts_as_the_safety_net():
    class Never:
        def solve(self, instance, guess, trial=1):
            return SolveResult(False, None, None, "nothing", trials=trial)

    class Before:  # answers with the before-scene, which verify accepts
        def solve(self, instance, guess, trial=1):
            return SolveResult(True, instance.before_placement, 0.0, "before", trials=trial)

    inst = sample_instance(np.random.default_rng(0))
    rescued = SolverPolicy(Never(), guess="x", fallback=[Before(), Never()]).solve(inst)
    assert rescued.status == "before" and rescued.trials == 2
    assert rescued.extras["fallback_stage"] == 1 and not rescued.extras["fallback_used"]
    netted = SolverPolicy(Never(), guess="x", fallback=[Never(), Before()]).solve(inst)
    assert netted.extras["fallback_stage"] == 2 and netted.extras["fallback_used"] and netted.trials == 3
    direct = SolverPolicy(Before(), guess="x", fallback=[Never()]).solve(inst)
    assert direct.extras["fallback_stage"] == 0 and direct.trials == 1


def test_knn_exact_diverse_answers_as_knn_exact_where_a_neighbour_verifies(library):
    """Its first 20 candidates are knn_exact's, so it differs only where knn_exact falls back."""
    from bookplace import fitted_learner

    learner = fitted_learner("knn_exact", library)
    plain, diverse = (
        make_policy("knn_exact", learner=learner),
        make_policy("knn_exact_diverse", learner=learner),
    )
    for i in range(6):
        inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i))
        a, b = plain.solve(inst), diverse.solve(inst)
        if not a.extras["fallback_used"]:
            np.testing.assert_array_equal(a.placement, b.placement)
            assert a.trials == b.trials


def test_knn_exact_diverse_ranked_answers_no_dearer_than_its_first_verified(library):
    """Ranking the first 12 re-solves: wherever the rank-3 route's answer is one of those 12, the
    ranked one's model objective is at most its."""
    from bookplace import fitted_learner

    learner = fitted_learner("knn_exact", library)
    plain = make_policy("knn_exact_diverse", learner=learner)
    ranked = make_policy("knn_exact_diverse_ranked", learner=learner)
    compared = 0
    for i in range(6):
        inst = sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i))
        a, b = plain.solve(inst), ranked.solve(inst)
        assert verify(inst, b.placement).success
        if not a.extras["fallback_used"] and a.trials <= 12:
            assert b.objective <= a.objective + 1e-6
            assert b.trials == 12  # the 12 solved up front
            compared += 1
    assert compared >= 4


class _FakeKNN:
    """Proposes fixed vectors whose strongest z spell the given mode patterns, nearest first."""

    def __init__(self, patterns: list[tuple[int, ...]]) -> None:
        from solvers.model import Layout

        layout = Layout(3)
        self.rows = []
        for pattern in patterns:
            x = np.zeros(layout.n_vars)
            for body, pick in enumerate(pattern):
                x[layout.z(body, layout.modes(body)[pick])] = 1.0
            x[0] = len(self.rows)  # every row distinct
            self.rows.append(x)

    def propose(self, theta, k):
        return [r.copy() for r in self.rows[:k]]


def test_mode_diverse_keeps_the_head_then_adds_each_missing_mode_pattern_once():
    from bookplace.policies.composites import ModeDiverse

    a, b, c = (0, 0, 0, 0), (1, 0, 0, 0), (0, 2, 0, 1)
    knn = _FakeKNN([a] * 3 + [a, b, a, b, c, a, c, b])
    out = ModeDiverse(knn, 3, head=3, extra=5, pool=11).propose(None, 8)
    assert [x[0] for x in out] == [0, 1, 2, 4, 7]  # the head, then b's and c's nearest, a never again
    assert len(ModeDiverse(knn, 3, head=3, extra=0, pool=11).propose(None, 8)) == 3
    assert [x[0] for x in ModeDiverse(knn, 3, head=4, extra=1, pool=11).propose(None, 8)] == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="pool >= head \\+ extra"):
        ModeDiverse(knn, 3, head=20, extra=20, pool=30)


@pytest.mark.parametrize("n_books", [0, 9, 10**300, "3", None])
def test_make_policy_refuses_an_n_without_a_shelf_before_building_anything(n_books):
    """A huge N once reached ModeDiverse's layout before any factory's shelf refused it (the fuzz
    worker was killed out of memory): make_policy refuses it first, naming n_books."""
    with pytest.raises(ValueError, match="n_books must be an int in 1..8"):
        make_policy("knn_exact_diverse_ranked", n_books=n_books, learner=object())
