"""Minari export: solver rollouts written, loaded back, and equal to what the env and solver did."""

import sys

import gymnasium as gym
import numpy as np
import pytest

from bookplace.collect import GenerationConfig, generate
from bookshelf_env import Shelf, verify
from bookshelf_env.env import FAILURE_REWARD, action_to_placement, placement_to_action
from learners.dataset import load
from solvers.constructive import constructive_placement

minari = pytest.importorskip("minari")
h5py = pytest.importorskip("h5py")

from learners.minari_export import (  # noqa: E402
    VIOLATION_KINDS,
    SolveInfo,
    episode_seeds,
    episode_verdicts,
    export_dataset,
    export_rollouts,
    load_dataset,
)


def constructive_actor(obs, instance):
    return placement_to_action(constructive_placement(instance), Shelf())


def test_rollouts_load_back_equal_to_the_env_and_the_actor(tmp_path):
    seeds = [11, 12, 13]
    export_rollouts("test/constructive-v0", constructive_actor, seeds, data_path=tmp_path, progress=False)
    ds = load_dataset("test/constructive-v0", data_path=tmp_path)
    assert ds.total_episodes == 3 and ds.total_steps == 3
    assert episode_seeds(ds).tolist() == seeds
    env = gym.make("BookPlace-v0")
    for seed, ep in zip(seeds, ds.iterate_episodes(), strict=True):
        obs, _ = env.reset(seed=seed)
        action = constructive_actor(obs, env.unwrapped.instance)
        _, reward, terminated, truncated, _ = env.step(action)
        np.testing.assert_array_equal(ep.observations, np.stack([obs, obs]))
        np.testing.assert_array_equal(ep.actions[0], action)
        assert ep.rewards[0] == pytest.approx(reward, rel=1e-12)
        assert ep.rewards[0] > FAILURE_REWARD  # the constructive baseline solves these
        assert ep.terminations.tolist() == [terminated] and ep.truncations.tolist() == [truncated]
    assert ds.recover_environment().spec.id == "BookPlace-v0"


@pytest.mark.parametrize("n_books", [3, 2, 5])
def test_stored_labels_replay_with_the_verdicts_they_were_stored_with(tmp_path, n_books):
    """At every N the actions are scaled by that N's shelf, so the env's verdicts are the stored ones."""
    data_dir = tmp_path / "data"
    generate(GenerationConfig(n=4, n_books=n_books, shard_size=2, jobs=1, progress=False), data_dir)
    rows = load(data_dir)
    export_dataset(data_dir, "test/labels-v0", data_path=tmp_path / "minari", progress=False)
    ds = load_dataset("test/labels-v0", data_path=tmp_path / "minari")
    has_placement = np.all(np.isfinite(rows["placement"].reshape(len(rows), -1)), axis=1)
    assert ds.total_episodes == int(has_placement.sum()) >= 1
    keep = np.flatnonzero(has_placement)
    assert episode_seeds(ds).tolist() == rows["seed"][keep].tolist()
    verdicts = episode_verdicts(ds)
    for i, ep, verdict in zip(keep, ds.iterate_episodes(), verdicts, strict=True):
        np.testing.assert_allclose(ep.observations[0], rows["theta"][i], atol=1e-4)  # float32 obs
        assert (ep.rewards[0] > FAILURE_REWARD) == bool(rows["success"][i])
        # the infos carry the verdict the dataset stored: success, cost and the violation kinds
        assert verdict["success"] == bool(rows["success"][i])
        kinds = {k for k, a in verdict["violation_amount"].items() if a != 0}
        stored = {k for k in str(rows["violations"][i]).split(",") if k}
        assert kinds == stored, (kinds, stored)
        assert verdict["cost"] >= 0
        # the solver's side is the label's own: claim, status, objective, time; seed in infos and metadata
        assert verdict["solver_claimed"] == bool(rows["found"][i])
        assert verdict["solver_status"] == str(rows["status"][i])
        assert verdict["solver_objective"] == rows["objective"][i]
        assert verdict["solve_time_s"] == rows["solve_time"][i]
        assert verdict["fallback_stage"] == -1  # a label does not store one
        assert verdict["seed"] == int(rows["seed"][i])
    assert f"{len(keep)} of {len(rows)} rows exported" in ds.storage.metadata["description"]


def _lifted_actor(obs, instance):
    """The constructive placement with the book in hand 11 px up on odd seeds' shelves: fails there."""
    action = constructive_actor(obs, instance)
    if int(round(float(obs[-1]))) % 2:
        action[-2] += 0.2  # y of the book in hand, 0.2 × 110 / 2 = 11 px
    return action


def test_infos_carry_cost_success_and_violations_equal_to_verify(tmp_path):
    seeds = list(range(20, 28))
    export_rollouts("test/lifted-v0", _lifted_actor, seeds, data_path=tmp_path, progress=False)
    ds = load_dataset("test/lifted-v0", data_path=tmp_path)
    env = gym.make("BookPlace-v0")
    outcomes = set()
    for seed, ep, got in zip(seeds, ds.iterate_episodes(), episode_verdicts(ds), strict=True):
        assert set(ep.infos) == {
            "success", "cost", "objective", "violations", "violation_amount", "solver_claimed",
            "solver_status", "solver_objective", "solve_time_s", "fallback_stage", "seed",
        }  # fmt: skip
        assert len(ep.infos["success"]) == len(ep.observations) == 2  # the reset's entry, the step's
        env.reset(seed=seed)
        inst = env.unwrapped.instance
        want = verify(inst, action_to_placement(ep.actions[0], inst.shelf, inst.n_books))
        assert got["success"] == want.success == (ep.rewards[0] > FAILURE_REWARD)
        assert got["cost"] == pytest.approx(want.cost, rel=1e-9, abs=1e-9)
        assert got["violations"] == "; ".join(str(v) for v in want.violations)
        assert got["objective"] == pytest.approx(want.objective, rel=1e-9)
        # a plain actor is no solver: its side of the infos says "not recorded"
        assert (got["solver_claimed"], got["solver_status"], got["fallback_stage"]) == (False, "", -1)
        assert np.isnan(got["solver_objective"]) and np.isnan(got["solve_time_s"])
        assert set(got["violation_amount"]) == set(VIOLATION_KINDS)
        for kind in VIOLATION_KINDS:
            amount = sum(v.amount for v in want.violations if v.kind == kind)
            assert got["violation_amount"][kind] == pytest.approx(amount, abs=1e-9)
        outcomes.add(want.success)
    assert outcomes == {True, False}  # both kinds of episode were checked


def test_an_existing_id_is_refused_unless_overwritten(tmp_path):
    export_rollouts("test/x-v0", constructive_actor, [1], data_path=tmp_path, progress=False)
    with pytest.raises(ValueError, match="exists already"):
        export_rollouts("test/x-v0", constructive_actor, [2], data_path=tmp_path, progress=False)

    def broken(obs, instance):
        raise RuntimeError("actor died")

    with pytest.raises(RuntimeError, match="actor died"):
        export_rollouts("test/x-v0", broken, [2], data_path=tmp_path, overwrite=True, progress=False)
    assert episode_seeds(load_dataset("test/x-v0", data_path=tmp_path)).tolist() == [1]  # kept
    export_rollouts("test/x-v0", constructive_actor, [2], data_path=tmp_path, overwrite=True, progress=False)
    assert episode_seeds(load_dataset("test/x-v0", data_path=tmp_path)).tolist() == [2]


def test_without_minari_the_error_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "minari", None)
    with pytest.raises(ImportError, match=r"bookplace\[minari\]"):
        export_rollouts("test/y-v0", constructive_actor, [1], data_path=tmp_path, progress=False)


def test_the_cli_exports_a_method_and_reports_its_success(tmp_path, capsys):
    from bookplace.commands import train

    code = train.main(
        ["export-minari", "--method", "constructive", "--n", "3", "--dataset-id", "test/cli-v0",
         "--data-path", str(tmp_path)]
    )  # fmt: skip
    assert code == 0
    assert "3 episodes, 100.0% verified successes" in capsys.readouterr().out
    assert train.main(["export-minari", "--dataset-id", "bad id", "--data-path", str(tmp_path)]) == 2
    assert "Malformed dataset ID" in capsys.readouterr().err
    missing = ["export-minari", "--data", str(tmp_path / "none"), "--data-path", str(tmp_path)]
    assert train.main(missing) == 2
    assert "holds no dataset" in capsys.readouterr().err


class _ScriptedPolicy:
    """A policy whose answers are the constructive placement with the solver's side set per seed:
    every value the infos must carry back, fallback stages and a missing objective included."""

    def __init__(self):
        self.results = {}

    def solve(self, instance):
        from solvers.result import SolveResult

        k = len(self.results)
        result = SolveResult(
            found=k % 2 == 0, placement=constructive_placement(instance),
            objective=None if k == 1 else -1000.0 - k, status=f"status {k}: ünïcode",
            wall_time=0.125 * (k + 1), extras={"fallback_stage": k},
        )  # fmt: skip
        self.results[float(instance.theta[0])] = result
        return result


def test_a_minari_round_trip_reads_every_info_field_back(tmp_path):
    """Written by export_rollouts, read back through Minari alone (no helper) and episode_verdicts:
    the solver's claim, status, objective, time and fallback stage, the verdict, and the seed."""
    from learners.minari_export import policy_actor

    policy = _ScriptedPolicy()
    seeds = [31, 32, 33]
    export_rollouts("test/infos-v0", policy_actor(policy), seeds, data_path=tmp_path, progress=False)
    ds = load_dataset("test/infos-v0", data_path=tmp_path)
    # the seed through Minari's own fields: each episode's metadata, and the infos
    meta = list(ds.storage.get_episode_metadata(ds.episode_indices))
    assert [m["seed"] for m in meta] == seeds
    env = gym.make("BookPlace-v0")
    for k, (seed, ep, got) in enumerate(zip(seeds, ds.iterate_episodes(), episode_verdicts(ds), strict=True)):
        env.reset(seed=seed)
        inst = env.unwrapped.instance
        result = policy.results[float(inst.theta[0])]
        assert ep.infos["seed"].tolist() == [seed, seed] and got["seed"] == seed
        assert got["solver_claimed"] is (k % 2 == 0) == result.found
        assert got["solver_status"] == f"status {k}: ünïcode"
        if k == 1:
            assert np.isnan(got["solver_objective"])  # no objective: NaN
        else:
            assert got["solver_objective"] == -1000.0 - k
        assert got["solve_time_s"] == 0.125 * (k + 1)
        assert got["fallback_stage"] == k
        want = verify(inst, action_to_placement(ep.actions[0], inst.shelf, inst.n_books))
        assert got["success"] == want.success and got["cost"] == pytest.approx(want.cost, abs=1e-9)
        assert got["objective"] == pytest.approx(want.objective, rel=1e-9)
        # the reset's entry says "nothing yet"
        assert not ep.infos["solver_claimed"][0] and ep.infos["fallback_stage"][0] == -1
    metadata = ds.storage.metadata
    for key in ("algorithm_name", "description", "code_permalink", "dataset_id"):
        assert isinstance(metadata[key], str), (key, metadata[key])
    assert metadata["code_permalink"].startswith("bookplace ")
    assert metadata["author"] == {"bookplace"}  # Minari's schema: a set of author names


def test_solve_info_refuses_bad_values():
    with pytest.raises(ValueError, match="fallback_stage"):
        SolveInfo(fallback_stage=-2)
    with pytest.raises(ValueError, match="status"):
        SolveInfo(status=3)


def test_the_cli_export_of_stored_labels_says_how_many_rows_it_dropped_and_why(tmp_path, capsys):
    from bookplace.commands import train
    from learners.minari_export import drop_message, select_rows

    data_dir = tmp_path / "data"
    generate(GenerationConfig(n=4, shard_size=2, jobs=1, progress=False), data_dir)
    rows = load(data_dir)
    kept, dropped = select_rows(rows, only_success=True, limit=1)
    placed = np.all(np.isfinite(rows["placement"].reshape(len(rows), -1)), axis=1)
    verified = placed & rows["success"].astype(bool)
    assert dropped == {
        "no placement (the solver returned nothing)": int((~placed).sum()),
        "not verified (only_success)": int((placed & ~verified).sum()),
        "beyond the limit": int(verified.sum()) - 1,
    }
    assert kept.tolist() == np.flatnonzero(verified)[:1].tolist()
    args = ["export-minari", "--data", str(data_dir), "--only-success", "--n", "1",
            "--dataset-id", "test/d-v0", "--data-path", str(tmp_path / "minari")]  # fmt: skip
    assert train.main(args) == 0
    assert drop_message(4, dropped) in capsys.readouterr().out
    assert drop_message(4, dropped).startswith("1 of 4 rows exported; dropped 3: ")
