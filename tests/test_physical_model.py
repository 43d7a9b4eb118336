"""The physical model profile (issue 14): leans need a real contact, friction and a lever.

Hand-built scenes with a known answer: a book leaning left on a lying neighbour's floor corner
(the paper's rows accept it, nothing holds it, the physical rows refuse it), the same book resting
on that neighbour's top corner (both accept it, the physics holds it), and the two cases of a
standing neighbour.
"""

from __future__ import annotations

import numpy as np
import pytest

from bookshelf_env.geometry import Book, Shelf, vertices
from bookshelf_env.instance import Instance
from bookshelf_env.verify import verify
from solvers.guesses import guess_from_placement
from solvers.model import FAMILIES, BookshelfModel, ModelConfig, theta_features

PHI = 0.3  # rad, the leaning book's tilt (its centre sits 2.3 px past its pivot: K2 holds)
LEANER = (20.0, 80.0)  # W, H
OTHERS = [(20.0, 60.0, 50.0), (20.0, 70.0, 75.0)]  # W, H, x of two upright books on the right


def _pose_from_pivot(pivot_x: float, phi: float = PHI) -> list[float]:
    """Pose of the leaner with its floor corner v3 at (pivot_x, 0), tilted left by ``phi``."""
    w, eta = LEANER[0] / 2, LEANER[1] / 2
    c, s = np.cos(phi), np.sin(phi)
    return [pivot_x + c * w - s * eta, s * w + c * eta, phi]


def _scene(neighbour: tuple[float, float], neighbour_pose: list[float], leaner_pose: list[float]) -> Instance:
    """Neighbour (book 0), the leaner (book 1), an upright book 2; the in-hand book upright, right."""
    (w2, h2, x2), (wh, hh, xh) = OTHERS
    placement = np.array([neighbour_pose, leaner_pose, [x2, h2 / 2, 0.0], [xh, hh / 2, 0.0]])
    books = (Book(*neighbour), Book(*LEANER), Book(w2, h2))
    return Instance(Shelf(), books, placement[:3], Book(wh, hh), before_placement=placement)


def _x(model: BookshelfModel, inst: Instance, line_through: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The model vector of the before-scene with pair (0, 1)'s line through two given points."""
    x = guess_from_placement(model, inst.sizes, inst.before_placement)
    p, q = line_through
    d = (q - p) / np.linalg.norm(q - p)
    a = np.array([d[1], -d[0]])
    if a @ inst.before_placement[0, :2] > a @ p:  # the left member (book 0) on the ≤ side
        a = -a
    lay, j = model.layout, model.layout.pair_of(0, 1)
    x[lay.pair(j, "a0")], x[lay.pair(j, "a1")], x[lay.pair(j, "b")] = a[0], a[1], a @ p
    return x


def _corners(inst: Instance) -> np.ndarray:
    return vertices(inst.sizes, inst.before_placement)  # (B, 4, 2): v1..v4 per book


def _worst(model: BookshelfModel, x: np.ndarray, inst: Instance) -> float:
    return max(model.max_violation(x, inst.theta).values())


LYING = (30.0, 60.0)  # the lying neighbour: 30 px high, its right end at x = −20
LYING_POSE = [-50.0, 15.0061, -np.pi / 2 + 2e-4]  # lying on its right side (LR), r00 above the 1e-4 margin


def _pivot_under_lying_top_corner(phi: float) -> float:
    """The pivot x at which a leaner tilted by ``phi`` has its face through the lying book's top-right
    corner (v4 of a book lying right)."""
    corner = vertices(np.array([LYING]), np.array([LYING_POSE]))[0, 3]
    return float(corner[0] + corner[1] * np.tan(phi))


def test_a_lean_on_a_lying_neighbours_floor_corner_is_paper_feasible_physically_infeasible_and_falls():
    inst = _scene(LYING, LYING_POSE, _pose_from_pivot(10.0))
    v = _corners(inst)
    paper, physical = BookshelfModel(3), BookshelfModel(3, ModelConfig.physical())
    # the paper's K1: the line through the neighbour's v1 (a floor corner here) and the top corner v4
    x_paper = _x(paper, inst, (v[0, 0], v[1, 3]))
    assert _worst(paper, x_paper, inst) < 1e-9
    # the physical rows put the pivot on the line too (the leaning face), and the neighbour's top
    # corner on that face: 20 px away, whatever the line
    x_face = _x(physical, inst, (v[1, 2], v[1, 3]))
    assert physical.max_violation(x_face, inst.theta)["K"] > 10.0
    assert physical.max_violation(x_paper, inst.theta)["K"] > 10.0
    verdict = verify(inst, inst.before_placement)
    assert not verdict.success
    assert any(viol.kind == "moved_by_physics" and 1 in viol.books for viol in verdict.violations)


def test_a_lean_on_a_lying_neighbours_top_corner_is_physically_feasible_and_stands():
    # 0.27 rad: the centre past the pivot by the 1 px margin (at 0.26 rad, where the statics need
    # 0.2× pymunk's floor friction, only 0.6 px), within μ = 0.04's friction rows (they refuse
    # 0.28 rad and more); at 0.3 rad (0.71×) pymunk lets it slide (test_friction_rows_refuse_...)
    inst = _scene(LYING, LYING_POSE, _pose_from_pivot(_pivot_under_lying_top_corner(0.27), 0.27))
    v = _corners(inst)
    physical = BookshelfModel(3, ModelConfig.physical())
    x_face = _x(physical, inst, (v[1, 2], v[1, 3]))
    assert _worst(physical, x_face, inst) < 1e-6
    assert verify(inst, inst.before_placement).success


@pytest.mark.parametrize("height", [85.0, 60.0])
def test_a_lean_on_a_standing_neighbours_face_needs_its_corner_below_the_neighbours_top(height):
    """Top corner v4 against the right face of an upright neighbour (x = −35): it stands when the
    neighbour is taller (85 px: v4 is 76 px high), it is a phantom above a 60 px neighbour."""
    neighbour, pose = (30.0, height), [-50.0, height / 2, 0.0]
    pivot_x = -35.0 + LEANER[1] * np.sin(PHI)
    inst = _scene(neighbour, pose, _pose_from_pivot(pivot_x))
    v = _corners(inst)
    paper, physical = BookshelfModel(3), BookshelfModel(3, ModelConfig.physical())
    x = _x(paper, inst, (v[0, 1], v[0, 0]))  # the neighbour's face: its v2 and v1
    assert _worst(paper, x, inst) < 1e-6  # the paper's rows take both
    taller = height >= LEANER[1]
    assert theta_features(inst.theta, 3)[0] == float(taller)  # [H_0 ≥ H_1]: which face carries it
    if taller:
        assert _worst(physical, x, inst) < 1e-6
        assert verify(inst, inst.before_placement).success
    else:
        # on a shorter neighbour the leaning face must carry its corner: 5 px off at any line
        x_face = _x(physical, inst, (v[1, 2], v[1, 3]))
        assert physical.max_violation(x_face, inst.theta)["K"] > 3.0
        assert not verify(inst, inst.before_placement).success


@pytest.mark.parametrize("phi", [0.3, 0.9])
def test_friction_rows_refuse_a_lean_the_floor_cannot_hold(phi):
    """Leans on the lying neighbour's top corner that pymunk lets slide: geometry fine, the floor's
    friction (μ = 0.04 in the rows) too little; the rows without friction accept them."""
    inst = _scene(LYING, LYING_POSE, _pose_from_pivot(_pivot_under_lying_top_corner(phi), phi))
    v = _corners(inst)
    without = BookshelfModel(3, ModelConfig.physical(lean_friction=None))
    x = _x(without, inst, (v[1, 2], v[1, 3]))
    assert _worst(without, x, inst) < 1e-6
    physical = BookshelfModel(3, ModelConfig.physical())
    assert physical.max_violation(x, inst.theta)["K"] > 0.1
    assert not verify(inst, inst.before_placement).success


def test_a_wall_lean_needs_contact_with_the_wall_not_a_seven_px_window():
    """Book 0 leaning left with its top corner 5 px from the left wall: inside the paper's window
    [L − δ, L + t_w + δ], not touching the wall."""
    paper, physical = BookshelfModel(3), BookshelfModel(3, ModelConfig.physical())
    shelf = Shelf()
    top_x = shelf.left + 5.0
    pivot_x = top_x + LEANER[1] * np.sin(PHI)
    placement = np.array([_pose_from_pivot(pivot_x), [0.0, 35.0, 0.0], [50.0, 30.0, 0.0], [75.0, 35.0, 0.0]])
    inst = Instance(
        shelf, (Book(*LEANER), Book(20, 70), Book(20, 60)), placement[:3], Book(20, 70),
        before_placement=placement,
    )  # fmt: skip
    x = guess_from_placement(paper, inst.sizes, placement)
    assert _worst(paper, x, inst) < 1e-6
    assert physical.max_violation(x, inst.theta)["K"] == pytest.approx(5.0 - paper.config.bin_offset)


def test_paper_rows_are_the_default_and_the_physical_rows_only_add_or_tighten():
    paper, physical = BookshelfModel(3), BookshelfModel(3, ModelConfig.physical())
    assert ModelConfig().profile_name == "paper" and ModelConfig.physical().profile_name == "physical"
    assert ModelConfig(lean_friction=0.2).profile_name == "custom"
    assert ModelConfig(floor_offset=0.1).profile_name == "custom"
    rng = np.random.default_rng(0)
    x, theta = rng.normal(size=paper.layout.n_vars) * 30, rng.uniform(10, 90, size=paper.theta_size)
    paper_labels = {r.label for r in paper.rows(x, theta)}
    physical_labels = {r.label for r in physical.rows(x, theta)}
    # the paper's K1 on a neighbour's v1 / v4 is kept for standing neighbours only
    assert paper_labels - physical_labels == set()
    added = {lab.split(":")[0] for lab in physical_labels - paper_labels}
    assert added <= {"K1", "K2", "K4", "K5", "L1", "L2", "L4", "L5"}
    with pytest.raises(ValueError, match="lean_friction"):
        ModelConfig(lean_friction=-1.0)
    with pytest.raises(ValueError, match="lean_support"):
        ModelConfig(lean_support="glue")
    with pytest.raises(ValueError, match="profile"):
        ModelConfig.profile("realistic")
    assert set(FAMILIES) == {r.family for r in physical.rows(x, theta)} | {"B", "D"}


# ---- the profile through the composition layer and evaluate.py ----
def _every_leaf(obj, seen=None) -> list:
    """Every object with a model_config reachable through any attribute, list, tuple or dict: the
    brute-force walk the composites' parts() walk must agree with."""
    seen = set() if seen is None else seen
    if id(obj) in seen or isinstance(obj, (str, bytes, int, float, np.ndarray, type)) or obj is None:
        return []
    seen.add(id(obj))
    out = [obj] if hasattr(obj, "model_config") else []
    if isinstance(obj, dict):
        children = list(obj.values())
    elif isinstance(obj, (list, tuple, set)):
        children = list(obj)
    else:
        children = list(getattr(obj, "__dict__", {}).values())
    for child in children:
        if type(child).__module__.split(".")[0] in ("bookplace", "solvers", "builtins"):
            out += _every_leaf(child, seen)
    return out


def test_make_policy_gives_every_solver_leaf_of_every_builtin_the_model_profile():
    from types import SimpleNamespace

    from bookplace import available_policies, make_policy, policy_spec
    from bookplace.policies.builtins import BUILTINS
    from bookplace.policies.composites import solver_leaves

    learner = SimpleNamespace(member_x_=np.zeros((1, 1)))  # factories only store it; nothing is proposed
    names = [b["name"] for b in BUILTINS]
    assert names and set(names) <= set(available_policies())
    for name in names:
        kwargs = {"learner": learner} if policy_spec(name).needs_data else {}
        paper, physical = make_policy(name, **kwargs), make_policy(name, model="physical", **kwargs)
        leaves = solver_leaves(physical)
        assert {id(x) for x in leaves} == {id(x) for x in _every_leaf(physical)}, name
        assert all(leaf.model_config == ModelConfig() for leaf in solver_leaves(paper)), name
        assert all(leaf.model_config == ModelConfig.physical() for leaf in leaves), name
        if name != "constructive":  # the rule-based baseline has no model
            assert leaves, name
    with pytest.raises(ValueError, match="profile"):
        make_policy("knn_exact", model="wobbly", learner=learner)


def test_evaluate_records_the_model_and_a_rerun_with_the_other_model_computes_anew():
    import bookplace.evaluation as evaluation
    from bookplace import policy_spec

    spec = policy_spec("mpcc_manual")
    paper = evaluation.EvalConfig(methods=("mpcc_manual",), model="paper")
    physical = evaluation.EvalConfig(methods=("mpcc_manual",), model="physical")
    assert evaluation.run_identity(paper, spec) != evaluation.run_identity(physical, spec)
    with pytest.raises(ValueError, match="--model"):
        evaluation.EvalConfig(model="glued")


SEEDS = range(1_000_000, 1_000_006)


@pytest.fixture(scope="module")
def seeded():
    from bookshelf_env.generator import GeneratorConfig, sample_instance

    return [sample_instance(np.random.default_rng(s), GeneratorConfig()) for s in SEEDS]


def test_physical_mpcc_claims_are_verified_on_seeded_instances(seeded):
    from bookplace import make_policy

    policy = make_policy("mpcc_constructive", model="physical")
    claimed = verified_claims = 0
    for inst in seeded:
        result = policy.solve(inst)
        if result.found:
            claimed += 1
            verified_claims += verify(inst, result.placement).success
    assert claimed >= 5
    assert verified_claims == claimed


def test_physical_pinned_qp_then_exact_resolve_from_the_before_scene_verifies(seeded):
    """The pinned QP (its structure with Θ's height comparisons as parameters) and the exact re-solve
    under the physical rows: from the before-scene's bits, every re-solved placement verifies."""
    from solvers.exact import ExactResolver
    from solvers.guesses import manual_guess
    from solvers.pinned_qp import PinnedQP, PinnedQPSettings

    config = ModelConfig.physical()
    pinned = PinnedQP(PinnedQPSettings(pinned=("modes", "theta", "a")), model_config=config)
    exact = ExactResolver(model_config=config)
    solved = 0
    for inst in seeded:
        layout = pinned.binary_layout(inst)
        qp = pinned.solve(inst, layout.encode(manual_guess(layout.model, inst)))
        if not qp.found:
            continue
        out = exact.solve(inst, qp.x)
        if out.found:
            solved += 1
            assert verify(inst, out.placement).success
    assert solved >= 3


def test_a_chain_of_leans_the_same_way_is_refused_by_the_physical_rows_only():
    model, physical = BookshelfModel(3), BookshelfModel(3, ModelConfig.physical())
    lay = model.layout
    x = np.zeros(lay.n_vars)
    for b, mode in enumerate(("UP", "KL", "KL", "UP")):
        x[lay.z(b, mode)] = 1.0
    rows = {r.label: r for r in physical.rows(x, np.full(physical.theta_size, 50.0))}
    assert float(rows["K5:b2.no_chain<="].expr) == 1.0  # 1 ≤ 0: book 2 leans on book 1, which leans
    assert float(rows["K5:b1.no_chain<="].expr) < 0  # book 1 leans on an upright book 0
    assert not any(r.label.startswith("K5") for r in model.rows(x, np.full(model.theta_size, 50.0)))
