"""Solver time limits bound the wall clock of the whole call, and no solver output reaches stdout."""

import time

import numpy as np
import pytest

from bookshelf_env import TEST_SEED_OFFSET, GeneratorConfig, sample_instance
from solvers.admm import ADMMSettings, ADMMSolver
from solvers.bonmin import BonminSettings, BonminSolver


def _instance(offset: int):
    return sample_instance(np.random.default_rng(TEST_SEED_OFFSET + offset), GeneratorConfig())


@pytest.fixture(scope="module")
def bonmin():
    solver = BonminSolver(BonminSettings(time_limit=2.0))
    yield solver
    solver.close()


# seeds 1, 2: Bonmin ran 4.7 s and 6.5 s against a 2 s bonmin.time_limit when it ran in-process
@pytest.mark.parametrize("offset", [2, 1])
def test_bonmin_returns_within_its_limit_and_prints_nothing(bonmin, capfd, offset):
    inst = _instance(offset)
    start = time.perf_counter()
    result = bonmin.solve(inst, "manual")
    assert time.perf_counter() - start <= 2.0 + 1.0
    assert not result.found and result.placement is None and result.objective is None
    out, _ = capfd.readouterr()
    assert out == ""


@pytest.mark.slow  # about 30 s: a Bonmin child cut off, restarted and asked again
def test_bonmin_answers_again_after_a_call_was_cut_off(bonmin):
    from dataclasses import replace

    bonmin.solve(_instance(1), "manual")  # a child that has answered (or been cut off) before
    before = bonmin._child.pid
    assert bonmin.solve(_instance(2), "manual").status == "wall-clock limit"
    restarted = bonmin._child
    assert restarted.pid != before and restarted.poll() is None  # killed, and a fresh one started
    # the same solver, its restarted child asked again: what is tested is that it answers, not how
    # fast (2.9 s on a quiet machine, past Bonmin's own 14 s share of a 20 s limit on a loaded one)
    bonmin.settings = replace(bonmin.settings, time_limit=90.0)
    try:
        result = bonmin.solve(_instance(6), "manual")
    finally:
        bonmin.settings = replace(bonmin.settings, time_limit=2.0)
    assert bonmin._child is restarted  # the answer came from the restarted child
    assert result.found and result.status != "wall-clock limit"


def test_admm_stops_at_its_overall_time_limit(capfd):
    solver = ADMMSolver(ADMMSettings.strict(time_limit=0.5))
    inst = _instance(0)  # the strict claim: 8 iterations (not converged) in 1.2 s
    solver.solve(inst, "manual")  # builds the blocks
    start = time.perf_counter()
    result = solver.solve(inst, "manual")
    assert time.perf_counter() - start <= 0.5 + 1.0
    assert result.status == "time limit" and not result.found
    assert result.wall_time <= 1.5
    assert capfd.readouterr().out == ""


def test_admm_time_limit_is_validated():
    with pytest.raises(ValueError, match="ADMMSettings.time_limit"):
        ADMMSettings(time_limit=0.0)


def test_the_full_miqp_keeps_its_limit_for_the_whole_call_start_included():
    """SCIP's own limit covered SCIP only: with the MPCC start and the pinned QP before it, a 1 s
    miqp_full took 1.5-1.7 s. The whole call now gets the limit (CI's load: a generous margin here;
    BENCHMARKS.md has the figures on 10 instances)."""
    from bookplace import make_policy

    policy = make_policy("miqp_full", time_limit=1.0)
    policy.solve(_instance(0))  # builds the models
    for offset in (1, 2, 3):
        start = time.perf_counter()
        policy.solve(_instance(offset))
        assert time.perf_counter() - start <= 1.0 + 0.5
