"""The MIBLP as data: layout, exact rows on known placements, backend neutrality, guesses."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from bookshelf_env.geometry import Book, Shelf, penetration_depth, vertices
from bookshelf_env.instance import Instance
from solvers.guesses import (
    guess_from_placement,
    in_hand_mode,
    manual_guess,
    separating_line,
    stored_mode,
)
from solvers.model import FAMILIES, BookshelfModel, Layout, ModelConfig

SIZES = np.array([[20.0, 80.0], [30.0, 60.0], [25.0, 70.0], [30.0, 70.0]])  # W, H; in-hand last
UPRIGHT = np.array([[-60.0, 40.0, 0.0], [-20.0, 30.0, 0.0], [20.0, 35.0, 0.0], [60.0, 35.0, 0.0]])


def _instance(before: np.ndarray | None = None) -> Instance:
    return Instance(
        Shelf(),
        tuple(Book(w, h) for w, h in SIZES[:3]),
        UPRIGHT[:3],
        Book(*SIZES[3]),
        before_placement=before,
    )


def test_n3_layout_has_18_binaries_92_variables_and_paper_pair_order():
    lay = Layout(3)
    assert lay.n_binaries == 18
    assert lay.n_vars == 4 * 14 + 6 * 3 + 18
    assert lay.pairs == ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
    assert len(set(lay.names)) == lay.n_vars
    assert lay.names[lay.z(3, "UP")] == "h.zUP"


@pytest.mark.parametrize("n", [1, 2, 5])
def test_layout_generalises_to_any_n(n):
    lay = Layout(n)
    assert lay.n_binaries == 5 * n + 3
    assert lay.n_pairs == (n + 1) * n // 2
    model = BookshelfModel(n)
    x = np.zeros(lay.n_vars)
    theta = np.zeros(5 * n + 2)
    assert set(model.max_violation(x, theta)) == set(FAMILIES) | {"integrality"}


def test_upright_spaced_placement_is_exactly_feasible():
    model = BookshelfModel(3)
    inst = _instance()
    x = guess_from_placement(model, SIZES, UPRIGHT)
    viol = model.max_violation(x, inst.theta)
    assert max(viol.values()) < 1e-9, viol
    assert model.binaries(x)[[2, 7, 12, 16]].tolist() == [1, 1, 1, 1]  # all UP
    np.testing.assert_allclose(model.placement(x), UPRIGHT, atol=1e-12)


def test_overlapping_placement_violates_separation_by_about_half_the_overlap():
    model = BookshelfModel(3)
    inst = _instance()
    overlapping = UPRIGHT.copy()
    overlapping[3, 0] = 30.0  # in-hand book (W = 30) pushed 17.5 px into book 2 (x = 20, W = 25)
    viol = model.max_violation(guess_from_placement(model, SIZES, overlapping), inst.theta)
    assert viol["E"] > 5.0
    assert viol["A"] < 1e-9 and viol["C"] < 1e-9


def test_floating_book_violates_its_mode_rows():
    model = BookshelfModel(3)
    lifted = UPRIGHT.copy()
    lifted[1, 1] += 10.0  # 10 px above the floor, still "upright"
    viol = model.max_violation(guess_from_placement(model, SIZES, lifted), _instance().theta)
    assert viol["I"] == pytest.approx(10.0 - 1.5)


def test_objective_plus_constant_is_the_squared_displacement():
    model = BookshelfModel(3)
    inst = _instance()
    moved = UPRIGHT.copy()
    moved[0, 0] += 3.0
    moved[2, 1] -= 4.0
    x = guess_from_placement(model, SIZES, moved)
    true_cost = model.objective(x, inst.theta) + model.objective_constant(inst.theta)
    assert true_cost == pytest.approx(25.0)


def test_rows_evaluate_the_same_in_casadi_and_numpy():
    model = BookshelfModel(3)
    inst = _instance()
    rng = np.random.default_rng(0)
    x_num = guess_from_placement(model, SIZES, UPRIGHT) + rng.normal(0, 0.1, model.layout.n_vars)
    xs, ps = ca.SX.sym("x", model.layout.n_vars), ca.SX.sym("p", model.theta_size)
    sym_rows = model.rows(xs, ps)
    num_rows = model.rows(x_num, inst.theta)
    g = ca.Function("g", [xs, ps], [ca.vertcat(*[r.expr for r in sym_rows])])
    f = ca.Function("f", [xs, ps], [model.objective(xs, ps)])
    np.testing.assert_allclose(
        np.asarray(g(x_num, inst.theta)).ravel(), [float(r.expr) for r in num_rows], atol=1e-9
    )
    assert float(f(x_num, inst.theta)) == pytest.approx(float(model.objective(x_num, inst.theta)))
    assert [(r.family, r.label) for r in sym_rows] == [(r.family, r.label) for r in num_rows]


def test_right_wall_window_is_paper_asymmetric_by_default_and_symmetric_as_option():
    # a single stored book leaning right with its top-right corner at x = 83 (wall inset 5 px)
    sizes = np.array([[20.0, 80.0], [20.0, 60.0]])
    t = -0.3
    pose = np.array([0.0, 0.0, t])
    corner = vertices(sizes[:1], pose[None])[0]
    pose[0] += 83.0 - corner[0, 0]  # v1.x = 83
    pose[1] -= corner[1, 1]  # v2 on the floor
    placement = np.vstack([pose, [-50.0, 30.0, 0.0]])
    theta = np.array([*pose, 80.0, 20.0, 60.0, 20.0])
    x = guess_from_placement(BookshelfModel(1), sizes, placement)
    assert BookshelfModel(1).binaries(x)[3] == 1  # KR
    paper = BookshelfModel(1).max_violation(x, theta)["L"]
    symmetric = BookshelfModel(1, ModelConfig(right_wall="symmetric")).max_violation(x, theta)["L"]
    assert paper == pytest.approx(88.0 - 1.5 - 83.0)
    assert symmetric == pytest.approx(0.0, abs=1e-9)


def test_bound_derived_big_m_is_small_and_constant_big_m_is_the_papers():
    assert BookshelfModel(3).big_m_length == 1e4
    derived = BookshelfModel(3, ModelConfig(big_m_rule="bounds"))
    assert derived.big_m_length == 176 + 2 * 110
    assert derived.big_m_sine == 2.0


@pytest.mark.parametrize(
    "kwargs",
    [{"shelf_width": -1.0}, {"big_m": float("nan")}, {"angle_offset": 1.5}, {"right_wall": "left"}],
)
def test_model_config_rejects_bad_values_naming_the_field(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ModelConfig(**kwargs)


def test_max_violation_rejects_bad_shapes_and_nan():
    model = BookshelfModel(3)
    with pytest.raises(ValueError, match="shape"):
        model.max_violation(np.zeros(10), np.zeros(17))
    x = np.zeros(model.layout.n_vars)
    x[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        model.max_violation(x, np.zeros(17))


def test_separating_line_is_exact_unit_and_orders_left_member_below():
    sizes = SIZES[:2]
    poses = np.array([[-40.0, 40.0, 0.4], [15.0, 30.0, -0.2]])
    assert penetration_depth(*vertices(sizes, poses)) < 0  # disjoint
    v = vertices(sizes, poses)
    a, b = separating_line(v[0], v[1])
    assert np.linalg.norm(a) == pytest.approx(1.0)
    assert np.all(v[0] @ a <= b) and np.all(v[1] @ a >= b)
    a2, b2 = separating_line(v[1], v[0])  # swapping members flips the normal
    assert np.all(v[1] @ a2 <= b2) and np.all(v[0] @ a2 >= b2)


def test_mode_rule_of_the_manual_guess():
    assert [stored_mode(t) for t in (1.5, -1.5, 0.01, 0.5, -0.5)] == ["LL", "LR", "UP", "KL", "KR"]
    assert [in_hand_mode(t) for t in (1.5, -1.5, 0.15)] == ["LL", "LR", "UP"]


def test_manual_guess_reads_the_before_scene_and_needs_it():
    model = BookshelfModel(3)
    before = UPRIGHT.copy()
    before[3, 2] = 0.15  # the removed book was slightly tilted; in hand it is guessed upright
    x = manual_guess(model, _instance(before))
    np.testing.assert_allclose(model.placement(x), before, atol=1e-12)
    assert model.binaries(x)[model.layout.z(3, "UP") - model.layout.z_start] == 1
    with pytest.raises(ValueError, match="before_placement"):
        manual_guess(model, _instance(None))


def test_rows_flagged_bilinear_are_exactly_the_nonlinear_ones():
    model = BookshelfModel(3)
    xs, ps = ca.SX.sym("x", model.layout.n_vars), ca.SX.sym("p", model.theta_size)
    rows = model.rows(xs, ps)
    for row in rows:
        assert ca.is_linear(row.expr, xs) == (not row.bilinear), row.label
    parts = {r.part for r in rows if r.bilinear}
    assert parts == {"C", "E", "F", "K1", "L1"}
    assert {r.part for r in rows if r.family == "K"} == {"K1", "K2", "K3"}


@pytest.mark.parametrize("n_books", [2, 3, 5])
def test_the_objective_of_an_array_is_that_of_the_same_numbers_as_a_list(n_books):
    """``objective`` of a float array and of a list of the same numbers (as symbolic x arrives) is
    the same float, bit for bit."""
    from bookshelf_env import GeneratorConfig, sample_instance

    rng = np.random.default_rng(n_books)
    for seed in range(20):
        inst = sample_instance(np.random.default_rng(seed), GeneratorConfig(n_books=n_books))
        model = BookshelfModel.for_instance(inst)
        x = rng.normal(scale=100, size=model.layout.n_vars)
        fast, generic = model.objective(x, inst.theta), model.objective(list(x), inst.theta)
        assert fast == generic and type(fast) is type(generic) is np.float64
