"""The rule placements of ``bookshelf_env.gap``: the constructive placement lives in the world so the
env's residual mode can use it without importing a solver; the baseline wraps it unchanged."""

import hashlib

import numpy as np

from bookshelf_env import gap as rule
from bookshelf_env import sample_instance, verify
from solvers import constructive as baseline

# SHA-256 of the (60, 4, 3) float64 placements of seeds 0..59 from solvers.constructive's own
# implementation at 1d19c49, before it moved here (34 of the 60 need the all-upright fallback); commit
# 656c58e compared the two functions placement by placement on the same seeds.
SEEDS_0_59_DIGEST = "44cbfd05a458eb50956440d183c3ebf919c56fe230cdbb173b089ae49cb1b551"


def test_the_baseline_is_the_worlds_rule():
    assert baseline.constructive_placement is rule.constructive_placement
    assert baseline.upright_placement is rule.upright_placement


def test_the_constructive_rule_is_bit_identical_to_the_old_baselines_on_60_seeds():
    placements, fallbacks = [], 0
    for seed in range(60):
        inst = sample_instance(np.random.default_rng(seed))
        new = rule.constructive_placement(inst)
        fallbacks += rule.gap_placement(inst) is None
        placements.append(new)
    assert fallbacks == 34  # both branches of the rule are compared
    assert hashlib.sha256(np.stack(placements).tobytes()).hexdigest() == SEEDS_0_59_DIGEST


def test_the_upright_fallback_is_verified_where_no_gap_fits(instances):
    for inst in instances[:30]:
        if rule.gap_placement(inst) is None:
            placement = rule.upright_placement(inst)
            assert placement is not None and verify(inst, placement).success
