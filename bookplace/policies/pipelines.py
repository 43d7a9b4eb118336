"""The built-in policies' factories: every pipeline (proposer → solver → repair/polish → fallback).

Each factory has the registry's signature ``(*, n_books, data, learner, **options) -> SolverPolicy``
and builds leaves of :mod:`solvers` and :mod:`learners`, joined by the composites of
:mod:`bookplace.policies.composites`; an MPCC method is built for a named strategy
(:mod:`bookplace.policies.mpcc_strategies`). The registry entries that name these factories are
:data:`bookplace.policies.builtins.BUILTINS`.
"""

from __future__ import annotations

from typing import Any

from bookplace.policies.composites import (
    BitsOrSolution,
    Chained,
    FromConstructive,
    MembersWithSolutions,
    ModeDiverse,
    StartedMIQP,
)
from bookplace.policies.mpcc_strategies import (
    FAST_STRATEGY,
    FAST_STRATEGY_TOP_K,
    PAPER_STRATEGY,
    mpcc_policy,
    mpcc_solver,
)
from bookplace.policies.solver_policy import SolverPolicy
from bookshelf_env.generator import shelf_for


# ---- factories ----
def _mpcc(strategy: str = PAPER_STRATEGY, time_limit: float | None = None) -> Any:
    return mpcc_solver(strategy, time_limit)


def _start_budget(time_limit: float) -> float:
    """The MPCC start's share of a whole-solve budget: at most its own 10 s, at most half of it."""
    return min(10.0, time_limit / 2)


def constructive(*, n_books: int, data: Any = None, learner: Any = None) -> SolverPolicy:
    from solvers.constructive import ConstructiveSolver

    return SolverPolicy(ConstructiveSolver(), guess=None, shelf=shelf_for(n_books))


def mpcc_zero(
    *, n_books: int, data: Any = None, learner: Any = None, mpcc_strategy: str = PAPER_STRATEGY
) -> SolverPolicy:
    return mpcc_policy(mpcc_strategy, shelf_for(n_books), guess="zero")


def mpcc_manual(
    *, n_books: int, data: Any = None, learner: Any = None, mpcc_strategy: str = PAPER_STRATEGY
) -> SolverPolicy:
    return mpcc_policy(mpcc_strategy, shelf_for(n_books), guess="manual")


def mpcc_constructive(
    *, n_books: int, data: Any = None, learner: Any = None, mpcc_strategy: str = FAST_STRATEGY
) -> SolverPolicy:
    from solvers.constructive import ConstructiveProposer

    shelf = shelf_for(n_books)
    return mpcc_policy(mpcc_strategy, shelf, proposer=ConstructiveProposer(shelf), k=1)


def admm(*, n_books: int, data: Any = None, learner: Any = None, finish: bool | None = None) -> SolverPolicy:
    """ADMM of formulation.md §7 from the manual guess, converging by the paper's kind of rule (its
    weights chosen on training seeds: solvers/admm.py); ``finish``: ours, the fixed-mode NLP solve
    when the loop stops unconverged (None: with the physical rows only)."""
    from solvers.admm import ADMMSettings, ADMMSolver

    return SolverPolicy(ADMMSolver(ADMMSettings(finish=finish)), guess="manual", shelf=shelf_for(n_books))


def admm_strict(*, n_books: int, data: Any = None, learner: Any = None) -> SolverPolicy:
    """ADMM with the strict claim (ours, the project's earlier default): the z weight is the big-M and
    the claim also needs the exact rows at rounded z within 1e-3 (``ADMMSettings.strict()``)."""
    from solvers.admm import ADMMSettings, ADMMSolver

    return SolverPolicy(ADMMSolver(ADMMSettings.strict()), guess="manual", shelf=shelf_for(n_books))


def admm_finish(*, n_books: int, data: Any = None, learner: Any = None) -> SolverPolicy:
    """The strict claim, then the finish when the loop stops unconverged (ours; measured so in
    BENCHMARKS.md, "The physical model")."""
    from solvers.admm import ADMMSettings, ADMMSolver

    solver = ADMMSolver(ADMMSettings.strict(finish=True))
    return SolverPolicy(solver, guess="manual", shelf=shelf_for(n_books))


def bonmin(*, n_books: int, data: Any = None, learner: Any = None) -> SolverPolicy:
    from solvers.bonmin import BonminSolver

    return SolverPolicy(BonminSolver(), guess="manual", shelf=shelf_for(n_books))


def miqp_full(
    *, n_books: int, data: Any = None, learner: Any = None, time_limit: float = 60.0, start: str = "mpcc"
) -> SolverPolicy:
    from solvers.miqp import MIQPSettings, MIQPSolver
    from solvers.pinned_qp import PinnedQP

    solver = StartedMIQP(
        MIQPSolver(MIQPSettings(time_limit=time_limit)),
        PinnedQP(),
        _mpcc(time_limit=_start_budget(time_limit)) if start == "mpcc" else None,
        start,
        time_limit=time_limit,  # the whole call: start, pinned QP and SCIP
    )
    return SolverPolicy(solver, guess="manual", shelf=shelf_for(n_books))


def knn_learner_x() -> Any:
    from learners.knn import KNNConfig, KNNProposer

    return KNNProposer(KNNConfig(target="x"))


def knn_learner_binaries() -> Any:
    from learners.knn import KNNConfig, KNNProposer

    return KNNProposer(KNNConfig(target="binaries"))


def coco_learner() -> Any:
    from learners.coco import CoCoConfig, CoCoProposer

    return CoCoProposer(CoCoConfig(hidden=10_000))  # the paper's (CoCo code's) layer


def coco_small_learner() -> Any:
    from learners.coco import CoCoConfig, CoCoProposer

    return CoCoProposer(CoCoConfig(hidden=1000))


def bc_learner() -> Any:
    from learners.bc import BCConfig, BCProposer

    return BCProposer(BCConfig(ensemble=3))


def _pinned_qp() -> Any:
    from solvers.pinned_qp import PinnedQP

    return PinnedQP()


def learner_mpcc(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 3,
    mpcc_strategy: str = PAPER_STRATEGY,
    stop_on: str = "solver",
) -> SolverPolicy:
    """A learner's top k continuous guesses as MPCC warm starts (knn_mpcc: the paper's Algorithm 1,
    which stops at the first candidate the solver solves; ``stop_on="verify"``: at the first one the
    verifier accepts, ours)."""
    return mpcc_policy(mpcc_strategy, shelf_for(n_books), proposer=learner, k=k, stop_on=stop_on)


def learner_mpcc_verified(
    *, n_books: int, data: Any = None, learner: Any, k: int = 3, mpcc_strategy: str = PAPER_STRATEGY
) -> SolverPolicy:
    """:func:`learner_mpcc` with verify in the loop (knn_mpcc_verified, bc_mpcc: ours)."""
    return learner_mpcc(n_books=n_books, learner=learner, k=k, mpcc_strategy=mpcc_strategy, stop_on="verify")


def knn_learner_duals() -> Any:
    from learners.knn import KNNConfig, KNNProposer

    return KNNProposer(KNNConfig(target="x", duals=True))


def knn_mpcc_fast(
    *, n_books: int, data: Any = None, learner: Any, k: int = 3, mpcc_strategy: str = FAST_STRATEGY_TOP_K
) -> SolverPolicy:
    """The neighbours' stored primal-dual solutions (x, lam_x, lam_g) as MPCC starts, fast strategy,
    verify in the loop (ours)."""
    return mpcc_policy(mpcc_strategy, shelf_for(n_books), proposer=learner, k=k, stop_on="verify")


def miqp_from_learner(
    *, n_books: int, data: Any = None, learner: Any, k: int = 10, stop_on: str = "solver"
) -> SolverPolicy:
    """A binary-vector learner's top k into the pinned QP (knn_miqp, coco_miqp: the paper's loop stops
    at the first QP-feasible candidate; ``stop_on="verify"``: at the first one verify accepts, ours)."""
    return SolverPolicy(_pinned_qp(), proposer=learner, k=k, shelf=shelf_for(n_books), stop_on=stop_on)


def miqp_from_learner_verified(*, n_books: int, data: Any = None, learner: Any, k: int = 10) -> SolverPolicy:
    """:func:`miqp_from_learner` with verify in the loop (knn_miqp_verified, coco_miqp_verified: ours)."""
    return miqp_from_learner(n_books=n_books, learner=learner, k=k, stop_on="verify")


def knn_miqp_polish(*, n_books: int, data: Any = None, learner: Any, k: int = 10) -> SolverPolicy:
    from solvers.polish import ExactPolisher

    solver = Chained(_pinned_qp(), ExactPolisher())
    return SolverPolicy(solver, proposer=learner, k=k, shelf=shelf_for(n_books), stop_on="verify")


def bc_direct(*, n_books: int, data: Any = None, learner: Any) -> SolverPolicy:
    from solvers.readout import ReadoutSolver

    return SolverPolicy(ReadoutSolver(), proposer=learner, k=1, shelf=shelf_for(n_books))


# ---- the verified routes (ours): exact re-solve, verify each candidate, constructive fallback ----
def _exact(max_iter: int | None = 30) -> Any:
    from solvers.exact import ExactResolver, ExactResolveSettings

    # a cap of 30 PIQP iterations: feasible re-solves converge in <= 22, so the cap only bounds the
    # time an infeasible candidate costs (benchmarks/run.py exact)
    return ExactResolver(ExactResolveSettings(max_iter=max_iter))


def _pinned_then_exact(pinned: tuple[str, ...]) -> Chained:
    """The pinned QP (``pinned`` bit groups; the rest of its cells free), then the exact re-solve."""
    from solvers.pinned_qp import PinnedQP, PinnedQPSettings

    return Chained(PinnedQP(PinnedQPSettings(pinned=pinned)), _exact())


def _constructive() -> Any:
    from solvers.constructive import ConstructiveSolver

    return ConstructiveSolver()


def _fallbacks(mpcc_step: bool) -> list[Any]:
    """The last resorts of the verified routes: optionally an MPCC from the constructive placement,
    then the constructive placement itself (it succeeds on every generated instance)."""
    return ([FromConstructive(_mpcc())] if mpcc_step else []) + [_constructive()]


def verified_route(
    solver: Any, proposer: Any, *, n_books: int, k: int, rank_first: int, mpcc_step: bool, fallback: bool
) -> SolverPolicy:
    """Our verified routes' shape: a proposer's top ``k`` into ``solver``, the first ``rank_first``
    verified cheapest first, each candidate judged by verify, then the fallbacks (``fallback``)."""
    return SolverPolicy(
        solver,
        proposer=proposer,
        k=k,
        shelf=shelf_for(n_books),
        stop_on="verify",
        fallback=_fallbacks(mpcc_step) if fallback else None,
        rank_first=rank_first,
    )


def knn_exact(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 20,
    rank_first: int = 3,
    mpcc_step: bool = False,
    fallback: bool = True,
) -> SolverPolicy:
    """The neighbours' stored solutions, each re-solved exactly (its modes, rotations, normals kept).

    The first ``rank_first`` re-solves are verified cheapest first: at 3, the mean cost falls by
    about a third for about 1.5 ms more per query (BENCHMARKS.md, "The verified route").
    """
    return verified_route(
        _exact(), learner, n_books=n_books, k=k, rank_first=rank_first, mpcc_step=mpcc_step, fallback=fallback
    )


def knn_exact_cheapest(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 20,
    mpcc_step: bool = False,
    fallback: bool = True,
) -> SolverPolicy:
    """knn_exact with all ``k`` re-solves verified cheapest first: the cheapest verified neighbour wins.

    Labels from several starts are expensive on the instances the manual MPCC cannot solve, and
    the nearest neighbours pass them on; ranking all 20 instead of 3 lowers the mean gap to the
    best known from 2.7 % to 0.5 % at 1000 rows, for about 20 re-solves per query (BENCHMARKS.md,
    "Every method's gap to the best known").
    """
    return knn_exact(
        n_books=n_books, data=data, learner=learner, k=k, rank_first=k, mpcc_step=mpcc_step, fallback=fallback
    )


def knn_exact_diverse(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 20,
    extra: int = 20,
    rank_first: int = 3,
    mpcc_step: bool = False,
    fallback: bool = True,
) -> SolverPolicy:
    """knn_exact's ``k`` neighbours, then up to ``extra`` more, each the nearest of a mode pattern the
    candidates before it lack (:class:`~bookplace.policies.composites.ModeDiverse`), before the
    safety net: the same answer as knn_exact wherever one of its ``k`` verifies."""
    proposer = ModeDiverse(learner, n_books, head=k, extra=extra)
    return verified_route(
        _exact(), proposer, n_books=n_books, k=k + extra, rank_first=rank_first, mpcc_step=mpcc_step,
        fallback=fallback,
    )  # fmt: skip


def knn_exact_diverse_ranked(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 20,
    extra: int = 20,
    rank_first: int = 12,
    mpcc_step: bool = False,
    fallback: bool = True,
) -> SolverPolicy:
    """knn_exact_diverse with its first ``rank_first`` re-solves verified cheapest first.

    On a shelf unlike the training ones the nearest neighbour in Θ is a weaker guide to the cheapest
    answer, while each candidate's exact re-solve is solved on the new shelf itself: ranking 12
    re-solves by their own objective instead of 3 more than halves knn_exact's gap to the best known
    on every shifted test set, for about 3× its time (BENCHMARKS.md, "Outside the training
    distribution"; ``rank_first`` 3, 8, 12, 20 were measured).
    """
    return knn_exact_diverse(
        n_books=n_books, data=data, learner=learner, k=k, extra=extra, rank_first=rank_first,
        mpcc_step=mpcc_step, fallback=fallback,
    )  # fmt: skip


def miqp_exact(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 20,
    pinned: tuple[str, ...] = ("modes", "theta", "a"),
    rank_first: int = 3,
    mpcc_step: bool = True,
    fallback: bool = True,
) -> SolverPolicy:
    """A binary-vector learner's top k → pinned QP (``pinned`` groups; the vertex cells free) →
    exact re-solve from its point (knn_miqp_exact: the paper's route, repaired).

    Top 20 rather than the paper's 10 (more candidates cost time only where the first ones fail);
    the first ``rank_first`` verified cheapest first; then an MPCC from the constructive placement
    (``mpcc_step``) and the constructive placement itself as last resorts.
    """
    return verified_route(
        _pinned_then_exact(tuple(pinned)),
        learner,
        n_books=n_books,
        k=k,
        rank_first=rank_first,
        mpcc_step=mpcc_step,
        fallback=fallback,
    )


def miqp_full_exact(
    *, n_books: int, data: Any = None, learner: Any = None, time_limit: float = 60.0
) -> SolverPolicy:
    """The full MIQP (MPCC start), then the exact re-solve from its McCormick point."""
    from solvers.miqp import MIQPSettings, MIQPSolver
    from solvers.pinned_qp import PinnedQP

    budget = _start_budget(time_limit)
    started = StartedMIQP(
        MIQPSolver(MIQPSettings(time_limit=time_limit)),
        PinnedQP(),
        _mpcc(time_limit=budget),
        time_limit=time_limit,
    )
    return SolverPolicy(Chained(started, _exact()), guess="manual", shelf=shelf_for(n_books))


def coco_miqp_exact(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 25,
    head_bits: int = 0,
    n_solutions: int = 6,
    mpcc_step: bool = True,
    fallback: bool = True,
) -> SolverPolicy:
    """CoCo over modes, each class's nearest training row: the binary vectors of the first
    ``head_bits`` rows (pinned QP, cells free → exact re-solve) and the stored solutions of the first
    ``n_solutions`` (exact re-solve) are solved first and verified cheapest first, then the rows'
    binary vectors in CoCo's order (``k`` candidates in all); then an MPCC from the constructive
    placement and the constructive placement itself.

    The levers, measured (BENCHMARKS.md, "coco_miqp_exact's levers"): mode classes with nearest
    rows instead of 66-bit classes (mean cost at 100 training instances 780 → ≈ 400), the head
    verified cheapest first, and the stored solutions beside the bits (≈ 400 → ≈ 285). Paying as it
    goes (issue 29): a stored solution's re-solve costs about a third of a binary vector's (pinned QP
    and re-solve) and won 275 of 300 queries among the old head of 3 bits and 5 solutions, so the
    head is now 6 solutions and the bits come after them (``head_bits=3, n_solutions=5`` is the
    old setting; BENCHMARKS.md, "The verified route's speed").
    """
    return verified_route(
        BitsOrSolution(_pinned_then_exact(("modes", "theta", "a")), _exact()),
        MembersWithSolutions(learner, head_bits, n_solutions),
        n_books=n_books,
        k=k,
        rank_first=head_bits + n_solutions,
        mpcc_step=mpcc_step,
        fallback=fallback,
    )


def coco_exact_learner() -> Any:
    """CoCo over the 18 mode bits (26 / 59 / 70 classes at 100 / 1000 / 5000 rows: learnable), each
    class proposing its training row nearest the query, whose θ and a sections the pinned QP reads.

    The 66-bit classes (modes, θ, a) it replaced are nearly one row each (94 / 802 of 100 / 1000
    rows): the top classes were far from the query and their verified answers cost 2–3× more
    (BENCHMARKS.md, "coco_miqp_exact's levers").
    """
    from learners.coco import CoCoConfig, CoCoProposer

    return CoCoProposer(
        CoCoConfig(
            hidden=1000,
            strategy="modes",
            propose_from="nearest",
            per_class=1,
            distinct_by="modes_theta_a",
            keep_x=True,
        )
    )
