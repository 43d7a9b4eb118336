"""The piecewise-McCormick MIQP: grids, the 130-bit layout, the row translation, a SCIP solve."""

import numpy as np
import pytest

from bookshelf_env import sample_instance, verify
from solvers.miqp import MIQPSettings, MIQPSolver
from solvers.model import FAMILIES, BookshelfModel, ModelConfig
from solvers.pinned_qp import PinnedQP
from solvers.polish import ExactPolisher
from solvers.relaxation import (
    BinaryLayout,
    GridConfig,
    bilinear_monomials,
    chord,
    corner_weights,
    cos_sin_boxes,
    first_section,
    poly_rows,
)


def test_binary_count_is_130_for_three_books():
    layout = BinaryLayout(BookshelfModel(3))
    sizes = {}
    for g in layout.groups:
        sizes[g.name.split(".")[0]] = sizes.get(g.name.split(".")[0], 0) + g.n_bits
    assert layout.n_z == 18
    assert sizes["theta"] == 12 and sizes["a0"] + sizes["a1"] == 36 and sizes["v"] == 64
    assert layout.n_bits == 130


def test_section_offsets_follow_the_paper_layout():
    layout = BinaryLayout(BookshelfModel(3))
    names = {g.name: g.offset for g in layout.groups}
    assert names["theta.b0"] == 18 and names["theta.b3"] == 27
    assert names["a0.j0"] == 30 and names["a1.j0"] == 48 and names["a1.j5"] == 63
    assert names["v.b0.v1.x"] == 66 and names["v.b0.v1.y"] == 68 and names["v.b3.v4.y"] == 128


def test_theta_boxes_and_chords_match_the_formulation_table():
    c, s = cos_sin_boxes(GridConfig().theta())
    np.testing.assert_allclose(c[0], [-0.0500, 0.4284], atol=1e-4)
    np.testing.assert_allclose(c[3], [0.9036, 1.0], atol=1e-4)
    np.testing.assert_allclose(s[0], [-1.0, -0.9036], atol=1e-4)
    np.testing.assert_allclose(s[7], [0.9036, 1.0], atol=1e-4)
    np.testing.assert_allclose(chord(*c[1]), [1.0776, -0.2492], atol=1e-4)
    np.testing.assert_allclose(chord(*s[0]), [-1.9036, -0.9036], atol=1e-4)


def test_a_and_vertex_grids():
    np.testing.assert_allclose(GridConfig().a()[[0, 3, 7]], [[-1.05, -0.70], [-0.30, 0.05], [0.70, 1.05]])
    np.testing.assert_allclose(GridConfig().v(-88, 88, 1.5), [[-89.5, -44], [-44, 0], [0, 44], [44, 89.5]])
    np.testing.assert_allclose(GridConfig().v(0, 110, 1.5)[[0, 3]], [[-1.5, 27.5], [82.5, 111.5]])


def test_first_section_takes_the_first_of_overlapping_sections():
    assert first_section(0.0, GridConfig().theta()) == 3
    assert first_section(0.0, GridConfig().a()) == 3
    assert first_section(0.0, GridConfig().v(-88, 88, 1.5)) == 1


def test_encoding_is_plain_binary_lsb_first():
    model = BookshelfModel(3)
    layout = BinaryLayout(model)
    x = np.zeros(model.layout.n_vars)
    x[model.layout.book(0, "r00")], x[model.layout.book(0, "r10")] = np.cos(0.6), np.sin(0.6)  # θ section 5
    bits = layout.encode(x)
    assert list(bits[18:21]) == [1, 0, 1]
    assert layout.sections(bits)[0] == 5


@pytest.mark.parametrize("profile", ["paper", "physical"])
def test_poly_rows_equal_the_model_rows_numerically(instances, profile):
    model = BookshelfModel(3, ModelConfig.profile(profile))
    inst = instances[0]
    rng = np.random.default_rng(0)
    x = rng.normal(size=model.layout.n_vars)
    families = tuple(f for f in FAMILIES if f not in ("B", "D"))
    exact = model.rows(x, inst.theta, families)
    for theta in (inst.theta, None):
        rows = poly_rows(model, theta, families)
        point = np.concatenate([x, model.extended_theta(inst.theta)])
        for r, (_, label, terms, lb, ub, gate) in zip(exact, rows, strict=True):
            value = sum(c * np.prod(point[list(k)]) for k, c in terms.items())
            assert value == pytest.approx(float(r.expr), abs=1e-9), label
            assert (lb, ub, gate) == (r.lb, r.ub, r.gate)


def test_twenty_squares_and_ninety_six_products_are_replaced():
    model = BookshelfModel(3)
    mono = bilinear_monomials(model, BinaryLayout(model), poly_rows(model, None, tuple(FAMILIES)))
    assert len(mono.squares) == 20 and len(mono.products) == 96


def test_corner_weights_reproduce_the_point():
    lam = corner_weights(0.3, 10.0, 2.5, 0.2, 0.55, 0.0, 44.0)
    corners = np.array([[0.2, 0.0], [0.2, 44.0], [0.55, 0.0], [0.55, 44.0]])
    assert lam.min() >= 0 and lam.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(lam @ corners, [0.3, 10.0], atol=1e-12)
    assert lam @ (corners[:, 0] * corners[:, 1]) == pytest.approx(2.5)


def test_settings_reject_bad_values():
    with pytest.raises(ValueError, match="time_limit"):
        MIQPSettings(time_limit=0)
    with pytest.raises(ValueError, match="gap"):
        MIQPSettings(gap=1.5)


def test_miqp_with_mpcc_start_is_self_consistent_with_the_pinned_qp():
    inst = sample_instance(np.random.default_rng(1))
    from bookplace.policies.composites import StartedMIQP
    from solvers.mpcc import MPCCSolver

    started = StartedMIQP(MIQPSolver(MIQPSettings(time_limit=30)), PinnedQP(), MPCCSolver())
    res = started.solve(inst, "manual")
    assert res.found and res.binaries.shape == (130,)
    assert res.extras["start"] == "full"  # the pinned QP completed the MPCC's bits into a full start
    assert res.placement.shape == (4, 3)
    pinned = PinnedQP().solve(inst, res.binaries)
    assert pinned.found
    assert pinned.objective == pytest.approx(res.objective, rel=1e-5, abs=1e-2)
    polished = ExactPolisher().polish(inst, res.x)
    assert polished.found and polished.max_violation < 1e-5
    assert verify(inst, polished.placement).feasible


@pytest.mark.slow
def test_exact_miblp_gives_a_dual_bound_below_the_mpcc():
    from solvers.miqp import solve_exact_miblp
    from solvers.mpcc import MPCCSolver

    inst = sample_instance(np.random.default_rng(2))
    m = MPCCSolver().solve(inst, "manual")
    e = solve_exact_miblp(inst, MIQPSettings(time_limit=60, gap=1e-4), start=m.x)
    assert e.extras["dual_bound"] <= m.objective + 1e-3
