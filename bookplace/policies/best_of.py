"""Several starts on one instance, each judged by ``verify``; the cheapest verified answer wins.

Why: a label from one start (the MPCC from the manual guess) verifies on about 61 % of training
instances; the MPCC from the constructive placement and the exact re-solve from it verify where it
fails, and each is the cheaper answer on some instances. ``train.py generate --label best`` labels
with this composite, and stores every start's verdict and objective beside the winner, so a
best-known cost per instance can be read off the dataset later.

Starts (:data:`START_NAMES`; tried in the order given, which also breaks ties):

- ``mpcc_manual``: the policy of that name (IPOPT from the before-scene, the paper's);
- ``mpcc_constructive``: the policy of that name (Uno, then capped IPOPT, from the constructive
  placement);
- ``exact_constructive``: knn_exact's chain with the constructive placement as its one candidate:
  the exact re-solve (modes, rotations and normals fixed from the constructive placement's poses)
  and, if verify rejects it, the constructive placement itself as the safety net.

The winner (:func:`pick_winner`): among the starts whose placement ``verify`` accepts, the lowest
model objective; objectives within ``tie_px2`` of it count as equal and the earliest start among
them wins, because the same answer found by two solvers differs by 0.1–0.3 px² of solver tolerance
(measured on N = 3), and the MPCC starts, which come first, carry multipliers. When no start
verifies, the start that claims success (``found``) with the lowest objective wins, else the one
with a placement and the lowest objective, else the first start.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from bookplace.policies.solver_policy import SolverPolicy
from bookshelf_env.generator import shelf_for
from bookshelf_env.instance import Instance
from bookshelf_env.verify import Verdict, verify
from solvers.result import SolveResult

START_NAMES = ("mpcc_manual", "mpcc_constructive", "exact_constructive")


@dataclass(frozen=True)
class BestOfSettings:
    """Which starts run, in which order, and when two objectives count as equal."""

    starts: tuple[str, ...] = START_NAMES
    tie_px2: float = 1.0  # px²: objectives this close to the lowest verified one tie (order decides)

    def __post_init__(self) -> None:
        if not isinstance(self.starts, tuple) or not self.starts:
            raise ValueError(f"BestOfSettings.starts must be a non-empty tuple, got {self.starts!r}")
        unknown = [s for s in self.starts if s not in START_NAMES]
        if unknown:
            raise ValueError(f"BestOfSettings.starts: unknown starts {unknown}; known: {START_NAMES}")
        if len(set(self.starts)) != len(self.starts):
            raise ValueError(f"BestOfSettings.starts must not repeat a start, got {self.starts!r}")
        if not isinstance(self.tie_px2, int | float) or not np.isfinite(self.tie_px2) or self.tie_px2 < 0:
            raise ValueError(f"BestOfSettings.tie_px2 must be a finite number >= 0, got {self.tie_px2!r}")

    def spec(self) -> dict[str, Any]:
        """What a best-labelled dataset depends on beyond the MPCC, model and verify settings (the
        starts' strategies and caps as the pipelines set them); not yet JSON-normalised."""
        from bookplace.policies.mpcc_strategies import FAST_STRATEGY, ITERATION_CAP, UNO_ITERATION_CAP
        from bookplace.policies.pipelines import _exact

        return {
            "starts": list(self.starts),
            "tie_px2": float(self.tie_px2),
            "mpcc_manual": {"strategy": "ipopt"},
            "mpcc_constructive": {
                "strategy": FAST_STRATEGY,
                "iteration_cap": ITERATION_CAP,
                "uno_iteration_cap": UNO_ITERATION_CAP,
            },
            "exact_constructive": {
                "exact": asdict(_exact().settings),
                "safety_net": "constructive",
            },
        }


@dataclass(frozen=True, eq=False)
class StartOutcome:
    """One start's answer on an instance and ``verify``'s verdict on its placement."""

    name: str
    result: SolveResult
    verdict: Verdict | None  # None when the start returned no placement
    time: float  # s, the start's wall clock including the verify

    @property
    def success(self) -> bool:
        return bool(self.verdict is not None and self.verdict.success)

    @property
    def objective(self) -> float:
        """The model objective of its placement, px² (NaN without one)."""
        return np.nan if self.result.objective is None else float(self.result.objective)

    @property
    def found(self) -> bool:
        return bool(self.result.found)

    @property
    def fallback(self) -> bool:
        """Whether the start's own safety net (the constructive placement) answered."""
        return bool(self.result.extras.get("fallback_used", False))


def pick_winner(outcomes: list[StartOutcome], tie_px2: float = 1.0) -> int:
    """The index of the winning start (module docstring): cheapest verified, ties to the earliest."""
    if not outcomes:
        raise ValueError("pick_winner needs at least one start's outcome")
    objectives = np.array([o.objective for o in outcomes])
    for pool in (
        [i for i, o in enumerate(outcomes) if o.success],
        [i for i, o in enumerate(outcomes) if o.found and o.result.placement is not None],
        [i for i, o in enumerate(outcomes) if o.result.placement is not None],
    ):
        finite = [i for i in pool if np.isfinite(objectives[i])]
        if finite:
            best = min(objectives[i] for i in finite)
            return min(i for i in finite if objectives[i] <= best + tie_px2)
        if pool:
            return pool[0]
    return 0


class ExactFromPlacement:
    """The exact re-solve from a placement: its poses become the model vector x (modes by the
    guesses' rule, exact separating lines) that the resolver fixes its modes, rotations and normals
    from. :class:`solvers.exact.ExactResolver` itself takes a model vector only."""

    def __init__(self, resolver: Any) -> None:
        self.solver = resolver

    def parts(self) -> tuple[Any, ...]:
        return (self.solver,)

    def solve(self, instance: Instance, guess: Any, trial: int = 1) -> SolveResult:
        from solvers.guesses import initial_guess_vector

        x = initial_guess_vector(self.solver.model_for(instance), instance, guess)
        return self.solver.solve(instance, x, trial=trial)


def start_policy(name: str, n_books: int = 3) -> SolverPolicy:
    """The policy of one start of :data:`START_NAMES` for N = ``n_books``."""
    from bookplace.policies import pipelines
    from bookplace.policies.composites import FromConstructive
    from bookplace.policies.pipelines import _exact, _fallbacks

    if name == "exact_constructive":
        return SolverPolicy(
            FromConstructive(ExactFromPlacement(_exact())),
            guess=None,
            shelf=shelf_for(n_books),
            stop_on="verify",  # the safety net answers when verify rejects the re-solve
            fallback=_fallbacks(mpcc_step=False),  # the MPCC from that placement is a start of its own
        )
    if name in START_NAMES:  # a built-in policy's own factory (the registry sits above this module)
        return getattr(pipelines, name)(n_books=n_books)
    raise ValueError(f"unknown start {name!r}; known: {START_NAMES}")


@dataclass(eq=False)
class BestOfStarts:
    """Run every start of ``settings`` on an instance and return the winner's result.

    ``solve(instance)`` returns the winning start's :class:`SolveResult` with ``wall_time`` the
    whole call (every start and verify) and ``extras["best_of"]`` = {``start``: its name,
    ``outcomes``: every :class:`StartOutcome`, ``verdict``: the winner's}. The starts' policies are
    built once, at the first solve.
    """

    n_books: int = 3
    settings: BestOfSettings = field(default_factory=BestOfSettings)
    _policies: dict[str, SolverPolicy] = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.n_books, int) or self.n_books < 1:
            raise ValueError(f"BestOfStarts.n_books must be an int >= 1, got {self.n_books!r}")
        if not isinstance(self.settings, BestOfSettings):
            raise ValueError(f"BestOfStarts.settings must be a BestOfSettings, got {self.settings!r}")

    @property
    def needs_before_scene(self) -> bool:
        return "mpcc_manual" in self.settings.starts

    def parts(self) -> tuple[SolverPolicy, ...]:
        """Every start's policy, built now (so ``make_policy(model=)`` reaches their solver leaves)."""
        return tuple(self.policy(name) for name in self.settings.starts)

    def policy(self, name: str) -> SolverPolicy:
        if name not in self._policies:
            self._policies[name] = start_policy(name, self.n_books)
        return self._policies[name]

    def outcomes(self, instance: Instance) -> list[StartOutcome]:
        """Every start's answer and verdict, in the settings' order."""
        out = []
        for name in self.settings.starts:
            start = time.perf_counter()
            res = self.policy(name).solve(instance)
            verdict = verify(instance, res.placement) if res.placement is not None else None
            out.append(StartOutcome(name, res, verdict, time.perf_counter() - start))
        return out

    def solve(self, instance: Instance) -> SolveResult:
        start = time.perf_counter()
        outcomes = self.outcomes(instance)
        win = outcomes[pick_winner(outcomes, self.settings.tie_px2)]
        extras = {
            **win.result.extras,
            "best_of": {"start": win.name, "outcomes": outcomes, "verdict": win.verdict},
            "stop_on": "verify",  # the cheapest answer verify accepts
        }
        return replace(win.result, wall_time=time.perf_counter() - start, extras=extras)


def best_of_starts(*, n_books: int, data: Any = None, learner: Any = None) -> BestOfStarts:
    """The labeller of ``train.py generate --label best`` as a method (registry id ``best_of_starts``):
    every start, the cheapest verified answer; a best-known reference on test instances, at the
    price of all three starts."""
    policy = BestOfStarts(n_books=n_books)
    policy.parts()  # built now, so that make_policy(model=) reaches their leaves
    return policy
