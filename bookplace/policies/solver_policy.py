"""A solver (plus an optional warm-start proposer) acting as a policy, stable-baselines3 style.

``SolverPolicy.solve(instance)`` tries its initial guesses in order (the proposer's top k, or the
one fixed guess) and returns the first result the solver calls found (``stop_on="solver"``, the
default and the paper's rule), or with ``stop_on="verify"`` the first whose placement ``verify``
accepts (an oracle the paper did not have: our routes' rule), with ``trials`` its 1-based index and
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

from bookshelf_env.generator import shelf_for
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
        shelf: the shelf an observation refers to (Θ does not carry it); default: the env's shelf
            for the observation's N (``bookshelf_env.shelf_for``, 176 × 110 px for N = 3).
        stop_on: ``"solver"`` (default, the paper's rule) stops at the first candidate the solver
            calls found; ``"verify"`` at the first whose placement ``bookshelf_env.verify`` accepts
            (ours). Either way the wall time covers the proposal, every solve and every
            verification up to the stop; ``extras["stop_on"]`` records the rule.
        then: further rounds: solvers that each try every candidate again, in order, after the
            previous round's solver had none accepted (e.g. Uno over the top k, then IPOPT over
            them). ``trials`` then counts the (candidate, round) attempts up to the returned one:
            candidate i of round r reports (r − 1)·k + i; ``extras["round"]`` is r.
        rank_first: solve the first ``rank_first`` candidates (of the first round) before judging
            any, then take them in order of their objective (found ones first, cheapest first), so
            the cheapest accepted one of them wins; the rest are tried one at a time as usual. 1
            (default) is plain rank order. ``trials`` then counts every candidate solved.
        fallback: an optional last resort: a solver, or a sequence of them tried in order, each
            called as ``solve(instance, None, trial)`` when nothing before it was accepted (e.g. an
            MPCC from the constructive placement, then the constructive placement itself, which
            succeeds on every generated instance). Each use is a trial; ``extras["fallback_stage"]``
            is the 1-based stage that answered (0: a candidate did) and ``extras["fallback_used"]``
            says whether the last stage, the safety net, did: success without it is the real figure.
    """

    def __init__(
        self,
        solver: Solver,
        guess: Any = "zero",
        proposer: Proposer | None = None,
        k: int = 1,
        shelf: Shelf | None = None,
        stop_on: str = "solver",
        fallback: Solver | Sequence[Solver] | None = None,
        then: Sequence[Solver] = (),
        rank_first: int = 1,
    ) -> None:
        if not isinstance(rank_first, int) or rank_first < 1:
            raise ValueError(f"SolverPolicy.rank_first must be an int >= 1, got {rank_first!r}")
        if not isinstance(k, int) or k < 1:
            raise ValueError(f"SolverPolicy.k must be an int >= 1, got {k!r}")
        if stop_on not in ("verify", "solver"):
            raise ValueError(f"SolverPolicy.stop_on must be 'verify' or 'solver', got {stop_on!r}")
        self.stop_on = stop_on
        self.solver, self.guess, self.proposer, self.k = solver, guess, proposer, k
        self.shelf = shelf  # None: the default shelf of each observation's N (bookshelf_env.shelf_for)
        if fallback is None:
            self.fallback: tuple[Solver, ...] = ()
        elif isinstance(fallback, Sequence):
            self.fallback = tuple(fallback)
        else:
            self.fallback = (fallback,)
        self.then = tuple(then)
        self.rank_first = rank_first
        self.last_result: SolveResult | None = None

    @property
    def needs_before_scene(self) -> bool:
        """True when the guess (or the solver) reads privileged information: the before-scene."""
        manual = self.proposer is None and isinstance(self.guess, str) and self.guess == "manual"
        solvers = (self.solver, *self.then)
        return manual or any(bool(getattr(s, "needs_before_scene", False)) for s in solvers)

    def parts(self) -> tuple[Any, ...]:
        """The solvers this policy runs: the first round's, the further rounds', the fallbacks."""
        return (self.solver, *self.then, *self.fallback)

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
        times = {"solve": 0.0, "backend": 0.0, "verify": 0.0}  # s, see extras["time_split"]

        def attempt(solver: Solver, guess: Any, trial: int) -> SolveResult:
            t0 = time.perf_counter()
            res = solver.solve(instance, guess, trial=trial)
            inner = float(res.extras.get("verify_time", 0.0))  # a Cascade choosing points
            times["solve"] += time.perf_counter() - t0 - inner
            times["verify"] += inner
            times["backend"] += res.solver_time
            return res

        def verified(res: SolveResult) -> bool:
            if res.extras.get("verify_success") is True:
                return True  # the solver (a Cascade) verified this very placement already
            t0 = time.perf_counter()
            ok = res.placement is not None and verify(instance, res.placement).success
            times["verify"] += time.perf_counter() - t0
            return ok

        result: SolveResult | None = None
        candidates = self._candidates(instance)
        proposal_time = time.perf_counter() - start
        accepted = False
        round_: int | None = None
        attempts = [(r, s, guess) for r, s in enumerate((self.solver, *self.then), 1) for guess in candidates]
        head = min(self.rank_first, len(candidates))
        ranked: list[SolveResult] = []
        if head > 1:  # solve the first candidates up front, then judge them cheapest first
            ranked = [attempt(self.solver, g, i) for i, g in enumerate(candidates[:head], start=1)]
            ranked.sort(key=lambda r: (not r.found, r.objective if r.objective is not None else np.inf))
        claimed = any(r.found for r in ranked)  # the paper's rule: some candidate's solver status was success
        n_done = 0
        for index, (stage, solver, guess) in enumerate(attempts):
            round_ = stage
            if index < len(ranked):
                result = replace(ranked[index], trials=head)
                n_done = head
            else:
                n_done += 1
                result = attempt(solver, guess, n_done)
                claimed = claimed or result.found
            if self.stop_on == "solver":
                accepted = result.found
            elif index == len(attempts) - 1 and not self.fallback:
                break  # the last candidate is returned whatever verify says: no need to ask it
            else:
                accepted = verified(result)
            if accepted:
                break
        stage_used = 0
        for stage_used, last_resort in enumerate(self.fallback if not accepted else (), start=1):
            n_done += 1
            result = attempt(last_resort, None, n_done)
            if stage_used == len(self.fallback) or verified(result):
                break  # the safety net's answer stands whatever verify says
        fallback_used = bool(self.fallback) and stage_used == len(self.fallback)
        solver_time = times["backend"]
        if result is None:  # the proposer had nothing to offer: a failed solve, not a crash
            result = SolveResult(False, None, None, "no candidates proposed", trials=0)
        extras = {
            **result.extras,
            "any_claimed": claimed,
            "stop_on": self.stop_on,
            "fallback_used": fallback_used,
            "fallback_stage": stage_used,
            "round": None if stage_used else round_,
            # s per query: proposer, solver calls (backend + Python around it), verifies choosing
            "time_split": {"proposal": proposal_time, **times},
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
        try:
            arr = np.asarray(obs, dtype=float)
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(f"obs must be Θ, an array of numbers: {e}") from None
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
                    "information not in the observation): call predict(obs, instance=env.unwrapped.instance) "
                    "or use a policy that needs Θ only (e.g. make_policy('mpcc_constructive'))"
                )
            shelf = self.shelf or shelf_for(n_books_from_theta(rows.shape[1]))
            instances = [Instance.from_theta(t, shelf) for t in rows]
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
