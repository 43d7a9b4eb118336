"""The shipped best-known reference: what it holds, that its entries verify, when a run's records
match it, and that the gap column then does not depend on the methods that share the run."""

import json

import numpy as np
import pytest

from bookplace.evaluation import record
from bookplace.evaluation.reference import read_reference, shipped_path, shipped_reference
from bookplace.evaluation.tables import IN_RUN, SHIPPED, markdown_table, objective_gap, summarise
from bookplace.policies.registry import make_policy
from bookshelf_env import TEST_SEED_OFFSET, Tolerances, sample_instance, verify


def test_the_package_ships_a_reference_of_the_standard_n3_test_set_with_its_provenance():
    ref = shipped_reference(3)
    assert ref is not None and ref.n_books == 3 and ref.env == "BookPlace-v0"
    assert sorted(ref.objectives) == [TEST_SEED_OFFSET + i for i in range(400)]
    prov = ref.provenance
    assert {"best_of_starts", "knn_exact_cheapest"} <= set(prov["methods"])
    assert len(prov["commit"]) == 40 and prov["date"].startswith("20") and prov["note"]
    assert sum(prov["wins"].values()) == 400
    assert shipped_reference(7) is None  # no reference of N = 7: the gap is then the run's own


def test_its_entries_are_verified_placements_of_the_instances_their_seeds_make():
    blob = json.loads(shipped_path(3).read_text())
    for entry in blob["instances"][::150]:  # 3 of the 400
        inst = sample_instance(np.random.default_rng(entry["seed"]))
        np.testing.assert_allclose(inst.theta, entry["theta"], atol=1e-5)
        verdict = verify(inst, np.array(entry["placement"]), Tolerances.preset("v0"))
        assert verdict.success, entry["seed"]
        assert verdict.objective == pytest.approx(entry["objective"], rel=1e-7)
        assert verdict.cost == pytest.approx(entry["cost"], rel=1e-6, abs=1e-6)


def _records(method: str, seeds: list[int]) -> list[dict]:
    policy = make_policy(method, n_books=3)
    out = []
    for seed in seeds:
        inst = sample_instance(np.random.default_rng(seed))
        out.append({**record(method, 0, seed, inst, policy.solve(inst), "rule"), "env": "BookPlace-v0"})
    return out


def test_a_run_matches_the_reference_only_on_its_instances():
    ref = shipped_reference(3)
    seeds = [TEST_SEED_OFFSET + i for i in (0, 7, 399)]
    recs = _records("constructive", seeds)
    assert ref.covers(recs)
    assert not ref.covers([])
    moved = [{**recs[0], "theta": (np.array(recs[0]["theta"]) + 1e-3).tolist()}]
    assert not ref.covers(moved)  # another generator's instance under the same seed
    assert not ref.covers([{**recs[0], "env": "BookPlace-v1"}])  # judged by another verifier
    assert not ref.covers([{**recs[0], "seed": TEST_SEED_OFFSET + 400}])  # beyond the 400
    assert not ref.covers([{**recs[0], "n_books": 2}])


def test_the_gap_of_a_method_does_not_depend_on_the_methods_that_share_the_run():
    seeds = [TEST_SEED_OFFSET + i for i in range(4)]
    alone = _records("constructive", seeds)
    # a companion that beats constructive everywhere (its objectives 2 % lower than constructive's)
    better = [{**r, "method": "mpcc_constructive", "objective": r["objective"] * 1.02} for r in alone]
    gaps = {}
    for shipped in (True, False):
        for name, recs in (("alone", alone), ("with a better companion", alone + better)):
            rows = summarise(recs, shipped=shipped)
            gaps[shipped, name] = next(r for r in rows if r["method"] == "constructive")["avg_gap"]
            assert rows[0]["gap_reference"] == (SHIPPED if shipped else IN_RUN)
    assert gaps[True, "alone"] == gaps[True, "with a better companion"]  # the shipped reference: stable
    assert gaps[False, "alone"] == "0.00%" != gaps[False, "with a better companion"]  # the run's own: not
    ref = shipped_reference(3)
    want = np.mean(
        [objective_gap(r["objective"], ref.objectives[r["seed"]]) for r in alone if r["verified_success"]]
    )
    assert gaps[True, "alone"] == f"{want:.2%}"
    assert "avg gap to shipped best known" in markdown_table(summarise(alone))
    assert "avg gap to best in this run" in markdown_table(summarise(alone, shipped=False))


def test_a_reference_file_of_another_format_is_refused(tmp_path):
    path = tmp_path / "x.json"
    path.write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match="not a best-known reference"):
        read_reference(path)
