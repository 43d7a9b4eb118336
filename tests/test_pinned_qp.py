"""The pinned QP: fixed pattern, feasible own labels, infeasible foreign ones, backend agreement."""

import warnings

import numpy as np
import pytest

from bookshelf_env import verify
from solvers.mpcc import MPCCSolver
from solvers.pinned_qp import PinnedQP, PinnedQPSettings
from solvers.polish import ExactPolisher


@pytest.fixture(scope="module")
def labelled(instances):
    mpcc = MPCCSolver()
    layout = PinnedQP().binary_layout(instances[0])
    out = []
    for inst in instances[:8]:
        r = mpcc.solve(inst, "manual")
        out.append((inst, layout.encode(r.x), r))
    return out


def test_own_mpcc_label_gives_a_feasible_qp_and_polish_restores_exactness(labelled):
    qp, polisher = PinnedQP(), ExactPolisher()
    inst, bits, mpcc = labelled[1]
    res = qp.solve(inst, bits)
    assert res.found and res.status == "solved" and res.extras["qp_residual"] < 1e-4
    assert res.placement.shape == (4, 3)
    polished = polisher.polish(inst, res.x)
    assert polished.found and polished.max_violation < 1e-5
    assert verify(inst, polished.placement).feasible
    assert polished.objective == pytest.approx(mpcc.objective, abs=1.0)


def test_the_polish_chain_answers_with_the_polished_point_and_keeps_the_raw_one(labelled):
    from bookplace.policies.composites import Chained

    inst, bits, _ = labelled[3]
    res = Chained(PinnedQP(), ExactPolisher()).solve(inst, bits)
    raw = res.extras["first"]
    assert raw.found and res.found and res.max_violation < 1e-5
    assert not np.allclose(res.placement, raw.placement)  # the raw QP point rides along as it was
    assert res.wall_time >= raw.wall_time


def test_both_product_forms_and_backends_agree(labelled):
    inst, bits, _ = labelled[2]
    objs = []
    for backend, form in (
        ("piqp", "corners"),
        ("piqp", "envelope"),
        ("osqp", "envelope"),
        ("qpsolvers:clarabel", "corners"),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = PinnedQP(PinnedQPSettings(backend=backend, product_form=form)).solve(inst, bits)
        assert res.found, (backend, form, res.status)
        objs.append(res.objective)
    assert np.ptp(objs) < 1e-2


def test_foreign_labels_are_detected_infeasible_and_backends_agree(labelled):
    piqp = PinnedQP()
    clarabel = PinnedQP(PinnedQPSettings(backend="qpsolvers:clarabel"))
    inst = labelled[0][0]
    verdicts = []
    for _, bits, _ in labelled[1:]:
        a = piqp.solve(inst, bits)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            b = clarabel.solve(inst, bits)
        assert a.found == b.found
        verdicts.append(a.found)
        if not a.found:
            assert a.placement is None and a.status == "primal_infeasible"
    assert not all(verdicts), "some foreign label must be infeasible"


def test_one_backend_object_is_kept_and_updated(labelled):
    qp = PinnedQP()
    for inst, bits, _ in labelled[:4]:
        qp.solve(inst, bits)
    assert len(qp._backends) == 1


def test_modes_that_are_not_one_hot_are_rejected_without_a_solve(labelled):
    inst, bits, _ = labelled[0]
    bad = bits.copy()
    bad[:5] = 0
    res = PinnedQP().solve(inst, bad)
    assert not res.found and res.status == "invalid_modes"


def test_bad_inputs_raise(labelled):
    inst, bits, _ = labelled[0]
    with pytest.raises(ValueError, match="shape"):
        PinnedQP().solve(inst, bits[:-1])
    with pytest.raises(ValueError, match="0/1"):
        PinnedQP().solve(inst, bits * 2)
    with pytest.raises(ValueError, match="backend"):
        PinnedQPSettings(backend="gurobi")


def test_freeing_the_vertex_cells_makes_foreign_candidates_feasible_more_often(labelled):
    """The bits a neighbour gets wrong most are the v cells; unpinned, their boxes are the whole range."""
    full, free = PinnedQP(), PinnedQP(PinnedQPSettings(pinned=("modes", "theta", "a")))
    pairs = [(labelled[i][0], labelled[(i + 1) % len(labelled)][1]) for i in range(len(labelled))]
    n_full = sum(full.solve(inst, bits).found for inst, bits in pairs)
    n_free = sum(free.solve(inst, bits).found for inst, bits in pairs)
    assert n_free > n_full
    inst, bits, _ = labelled[0]  # on its own label, freeing cells keeps it feasible and no worse
    own, relaxed = full.solve(inst, bits), free.solve(inst, bits)
    assert own.found and relaxed.found and relaxed.objective <= own.objective + 1e-3


def test_only_the_vertex_cells_may_be_unpinned():
    for bad in (("theta", "a"), ("modes", "cells"), ("modes", "theta"), ("modes", "a", "v"), ("modes",)):
        with pytest.raises(ValueError, match="pinned"):
            PinnedQPSettings(pinned=bad)
    assert PinnedQPSettings(pinned=("modes", "theta", "a", "v")) == PinnedQPSettings()
