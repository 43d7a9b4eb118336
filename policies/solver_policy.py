"""A solver (plus an optional warm-start proposer) acting as a policy, stable-baselines3 style.

``SolverPolicy.solve(instance)`` tries its initial guesses in order (the proposer's top k, or the
one fixed guess) and returns the first result whose placement ``verify`` accepts (or, with
``stop_on="solver"``, the first the solver calls found), with ``trials`` its 1-based index and
the wall time of the whole call: proposal, solves and the verifications that choose between
candidates (the last candidate is returned whatever its verdict, so it is not verified here).
``extras["any_claimed"]`` says whether any candidate's solver status was success (the paper's
rule). ``predict(obs)`` does the same from the observation Θ and returns the env's action. A
policy that reads the before-scene (``needs_before_scene``), which Θ does not carry, refuses an
instance without one and a ``predict`` without ``instance=``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, Protocol

import numpy as np

from bookshelf_env.geometry import Shelf, n_books_from_theta
from bookshelf_env.instance import Instance
from learners.base import Proposer
from solvers.result import SolveResult, result_action


class Solver(Protocol):
    """Anything that solves an instance from an initial guess (a leaf of :mod:`solvers`)."""

    def solve(self, instance: Instance, guess: Any = ..., trial: int = 1) -> SolveResult: ...


class SolverPolicy:
    """A solver as a policy: observation Θ (or an Instance) in, placement out.

    Args:
        solver: e.g. :class:`solvers.mpcc.MPCCSolver`.
        guess: the fixed initial guess when there is no proposer. ``"manual"`` reads the
            instance's before-scene, privileged information the observation does not carry, so
            ``predict`` on an observation alone raises unless ``instance=`` is given.
            ``"zero"`` and ``"theta"`` need Θ only.
        proposer: optional warm-start proposer; its top ``k`` candidates are tried in order.
        k: number of candidates to ask the proposer for.
        shelf: the shelf an observation refers to (Θ does not carry it); default 176 × 110 px.
        stop_on: ``"verify"`` (default) stops at the first candidate whose placement
            ``bookshelf_env.verify`` accepts; ``"solver"`` at the first the solver calls found
            (the paper's rule). Either way the wall time covers the proposal, every solve and
            every verification up to the stop.
        then: further rounds: solvers that each try every candidate again, in order, after the
            previous round's solver had none accepted (e.g. Uno over the top k, then IPOPT over
            them). ``trials`` then counts the (candidate, round) attempts up to the returned one:
            candidate i of round r reports (r − 1)·k + i; ``extras["round"]`` is r.
        fallback: an optional last resort, a solver called as ``fallback.solve(instance, None,
            trial)`` when no candidate was accepted (e.g. the constructive placement, which
            succeeds on every generated instance). Its use is counted as a trial and reported in
            ``extras["fallback_used"]``, so success without it can be read off the records.
    """

    def __init__(
        self,
        solver: Solver,
        guess: Any = "zero",
        proposer: Proposer | None = None,
        k: int = 1,
        shelf: Shelf | None = None,
        stop_on: str = "verify",
        fallback: Solver | None = None,
        then: Sequence[Solver] = (),
    ) -> None:
        if not isinstance(k, int) or k < 1:
            raise ValueError(f"SolverPolicy.k must be an int >= 1, got {k!r}")
        if stop_on not in ("verify", "solver"):
            raise ValueError(f"SolverPolicy.stop_on must be 'verify' or 'solver', got {stop_on!r}")
        self.stop_on = stop_on
        self.solver, self.guess, self.proposer, self.k = solver, guess, proposer, k
        self.shelf = shelf or Shelf()
        self.fallback = fallback
        self.then = tuple(then)
        self.last_result: SolveResult | None = None

    @property
    def needs_before_scene(self) -> bool:
        """True when the guess (or the solver) reads privileged information: the before-scene."""
        manual = self.proposer is None and isinstance(self.guess, str) and self.guess == "manual"
        solvers = (self.solver, *self.then)
        return manual or any(bool(getattr(s, "needs_before_scene", False)) for s in solvers)

    needs_instance = needs_before_scene  # the name predict's callers used before

    def _candidates(self, instance: Instance) -> list[Any]:
        if self.proposer is None:
            return [self.guess]
        return list(self.proposer.propose(instance.theta, self.k))[: self.k]

    def solve(self, instance: Instance) -> SolveResult:
        """Try the candidates in order; the first accepted result (see ``stop_on``), else the last."""
        from bookshelf_env.verify import verify

        if self.needs_before_scene and instance.before_placement is None:
            raise ValueError(
                "this policy reads the before-scene (the manual guess), and the instance has none "
                "(an instance rebuilt from Θ alone): use a policy that needs Θ only, e.g. "
                "make_policy('mpcc_constructive')"
            )
        start = time.perf_counter()
        solver_time = 0.0
        claimed = False  # the paper's rule: some candidate's solver status was success
        result: SolveResult | None = None
        candidates = self._candidates(instance)
        proposal_time = time.perf_counter() - start
        solve_time = verify_time = 0.0
        accepted = False
        round_: int | None = None
        attempts = [(r, s, guess) for r, s in enumerate((self.solver, *self.then), 1) for guess in candidates]
        for trial, (stage, solver, guess) in enumerate(attempts, start=1):
            round_ = stage
            t0 = time.perf_counter()
            result = solver.solve(instance, guess, trial=trial)
            t1 = time.perf_counter()
            inner_verify = float(result.extras.get("verify_time", 0.0))  # a Cascade choosing points
            solve_time += t1 - t0 - inner_verify
            verify_time += inner_verify
            solver_time += result.solver_time
            claimed = claimed or result.found
            if self.stop_on == "solver":
                accepted = result.found
            elif trial == len(attempts) and self.fallback is None:
                break  # the last candidate is returned whatever verify says: no need to ask it
            elif result.extras.get("verify_success") is True:
                accepted = True  # the solver (a Cascade) verified this very placement already
            else:
                accepted = result.placement is not None and verify(instance, result.placement).success
                verify_time += time.perf_counter() - t1
            if accepted:
                break
        fallback_used = False
        if not accepted and self.fallback is not None:
            result = self.fallback.solve(instance, None, trial=len(attempts) + 1)
            solver_time += result.solver_time
            fallback_used = True
        if result is None:  # the proposer had nothing to offer: a failed solve, not a crash
            result = SolveResult(False, None, None, "no candidates proposed", trials=0)
        extras = {
            **result.extras,
            "any_claimed": claimed,
            "fallback_used": fallback_used,
            "round": None if fallback_used else round_,
            # s per query: proposer, solver calls (backend + Python around it), verifies choosing
            "time_split": {
                "proposal": proposal_time,
                "solve": solve_time,
                "backend": solver_time,
                "verify": verify_time,
            },
        }
        result = replace(
            result, wall_time=time.perf_counter() - start, solver_time=solver_time, extras=extras
        )
        self.last_result = result
        return result

    def predict(
        self,
        obs: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
        instance: Instance | Sequence[Instance] | None = None,
    ) -> tuple[np.ndarray, Any]:
        """The action for Θ (one obs, or a batch of shape (n_envs, 5N+2)); state is passed through.

        On a failed solve the action encodes the solver's last iterate (or, without one, the
        stored books where they are and the in-hand book upright at the shelf's centre): the env
        then judges it, typically as a failure.

        Raises:
            ValueError: a malformed obs, an instance that does not match obs, or a manual guess
                without ``instance``.
        """
        arr = np.asarray(obs, dtype=float)
        batched = arr.ndim == 2
        rows = arr if batched else arr[None, :]
        if rows.ndim != 2:
            raise ValueError(f"obs must be Θ of shape (5N+2,) or (n_envs, 5N+2), got {arr.shape}")
        n_books_from_theta(rows.shape[1])  # raises on a bad length
        if not np.all(np.isfinite(rows)):
            raise ValueError("obs contains NaN or inf")
        if instance is None:
            if self.needs_before_scene:
                raise ValueError(
                    "this SolverPolicy reads the before-scene (the manual guess: privileged "
                    "information not in the observation): call predict(obs, instance=info['instance']) "
                    "or use a policy that needs Θ only (e.g. make_policy('mpcc_constructive'))"
                )
            instances = [Instance.from_theta(t, self.shelf) for t in rows]
        else:
            instances = [instance] if isinstance(instance, Instance) else list(instance)
            if len(instances) != len(rows):
                raise ValueError(f"got {len(instances)} instances for {len(rows)} observations")
            for t, inst in zip(rows, instances, strict=True):
                ref = inst.theta
                if t.shape != ref.shape or not np.allclose(t, ref, rtol=1e-5, atol=1e-3):
                    raise ValueError("the instance passed to predict does not match obs (Θ differs)")
        actions = [result_action(self.solve(inst), inst) for inst in instances]
        action = np.stack(actions) if batched else actions[0]
        return action, state
