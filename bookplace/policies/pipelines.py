"""The built-in policies: every pipeline (proposer → solver → repair/polish → fallback) in one place.

Each factory has the registry's signature ``(*, n_books, data, learner, **options) -> SolverPolicy``
and builds leaves of :mod:`solvers` and :mod:`learners`; the composite solvers here chain
leaves (a solver never builds another); :func:`mpcc_policy` builds an MPCC method for a named
strategy (:data:`MPCC_STRATEGIES`, selectable per method with ``mpcc_strategy=``):

- :class:`Chained`: a second solver started from the first one's solution vector (the pinned QP
  then the exact IPOPT polish with the modes fixed);
- :class:`Cascade`: leaves tried in order on the same guess until one's point is not rejected (the
  MPCC strategies of issue 15: Uno first, IPOPT when verify rejects Uno's placement);
- :class:`StartedMIQP`: the full MIQP started from the MPCC's solution, mapped to binaries and
  completed by the pinned QP into a full MIQP start (without a start SCIP found nothing in 60 s).

:data:`BUILTINS` lists the entries in the paper's Table I order, with the paper's figures
(:mod:`policies.paper`); :mod:`policies.registry` reads it (this module imports no registry).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from bookshelf_env.generator import shelf_for
from bookshelf_env.instance import Instance
from policies.paper import TABLE_I
from policies.solver_policy import SolverPolicy
from solvers.result import SolveResult


class Chained:
    """``second`` started from ``first``'s solution vector x; the second's result is the answer.

    When ``first`` finds nothing, its result is returned. ``found`` is the second's claim, the first
    result rides along in ``extras["first"]``, times add up both steps.
    """

    def __init__(self, first: Any, second: Any) -> None:
        self.first, self.second = first, second

    def solve(self, instance: Instance, guess: Any, trial: int = 1) -> SolveResult:
        raw = self.first.solve(instance, guess, trial=trial)
        if not raw.found or raw.x is None:
            return raw
        out = self.second.solve(instance, raw.x, trial=trial)
        return replace(
            out,
            wall_time=raw.wall_time + out.wall_time,
            solver_time=raw.solver_time + out.solver_time,
            extras={**out.extras, "first": raw},
        )


class Cascade:
    """Leaves tried in order on the same guess; the first whose point is not rejected is the answer.

    ``reject="verify"`` (default): a point is rejected when ``bookshelf_env.verify`` does not accept
    its placement (the issue 15 measurement's rule); ``"status"``: when the leaf does not claim
    success (``found``), no verify inside. The last leaf's result is returned whatever it is. One
    call is one candidate: ``trials`` stays the caller's ``trial`` (inner attempts are
    ``extras["attempts"]``, their statuses ``extras["attempt_statuses"]``). Times add up every
    attempt; the verify time spent choosing is ``extras["verify_time"]``; a result this cascade
    verified carries ``extras["verify_success"] = True``, so :class:`SolverPolicy` does not verify
    it again. ``name`` is recorded as ``extras["mpcc_strategy"]``.
    """

    def __init__(self, leaves: list[Any], reject: str = "verify", name: str = "") -> None:
        if not leaves:
            raise ValueError("Cascade needs at least one solver")
        if reject not in ("verify", "status"):
            raise ValueError(f"Cascade.reject must be 'verify' or 'status', got {reject!r}")
        self.leaves, self.reject, self.name = list(leaves), reject, name

    @property
    def needs_before_scene(self) -> bool:
        return any(getattr(leaf, "needs_before_scene", False) for leaf in self.leaves)

    def solve(self, instance: Instance, guess: Any, trial: int = 1) -> SolveResult:
        from bookshelf_env.verify import verify

        wall = solver_time = verify_time = 0.0
        statuses: list[str] = []
        verified = False
        for i, leaf in enumerate(self.leaves):
            out = leaf.solve(instance, guess, trial=trial)
            wall += out.wall_time
            solver_time += out.solver_time
            statuses.append(out.status)
            if i == len(self.leaves) - 1:
                break
            if self.reject == "status":
                if out.found:
                    break
                continue
            start = time.perf_counter()
            verified = out.placement is not None and verify(instance, out.placement).success
            verify_time += time.perf_counter() - start
            if verified:
                break
        extras = {
            **out.extras,
            "mpcc_strategy": self.name,
            "attempts": len(statuses),
            "attempt_statuses": statuses,
            "verify_time": verify_time,
        }
        if verified:
            extras["verify_success"] = True
        return replace(out, wall_time=wall + verify_time, solver_time=solver_time, extras=extras)


class StartedMIQP:
    """The full MIQP (SCIP) from a start: MPCC from ``guess`` → binaries → pinned QP → full start.

    ``start="mpcc"`` (default) solves the MPCC from the guess and maps its solution; ``"guess"``
    maps the guess itself (e.g. the before-scene, ``guess="manual"``); ``"none"`` starts cold.
    """

    def __init__(self, miqp: Any, pinned: Any, mpcc: Any = None, start: str = "mpcc") -> None:
        if start not in ("mpcc", "guess", "none"):
            raise ValueError(f"StartedMIQP.start must be 'mpcc', 'guess' or 'none', got {start!r}")
        if start == "mpcc" and mpcc is None:
            raise ValueError("StartedMIQP with start='mpcc' needs an MPCC solver")
        self.miqp, self.pinned, self.mpcc, self.start = miqp, pinned, mpcc, start

    def solve(self, instance: Instance, guess: Any = "manual", trial: int = 1) -> SolveResult:
        from solvers.guesses import initial_guess_vector

        start: Any = None
        if self.start != "none":
            layout = self.pinned.binary_layout(instance)
            if self.start == "mpcc":
                x = self.mpcc.solve(instance, guess).x
            else:
                x = initial_guess_vector(layout.model, instance, guess)
            if x is not None:
                bits = layout.encode(x)
                qp = self.pinned.solve(instance, bits)
                start = qp if qp.found else bits
        return self.miqp.solve(instance, start, trial=trial)


# ---- MPCC strategies: which leaves, in which order, and what rejects a point (issue 15) ----
# the iteration caps of the *_capped strategies, chosen from measured distributions (60 test
# instances, benchmarks/mpcc_strategies.py): IPOPT solves that verified took at most 79 iterations
# from the manual guess, 70 from the constructive one, 117 from a neighbour's primal-dual start;
# Uno's verified solves p90 28, at most 140; failed IPOPT solves averaged ~200 (up to 1000). On 400
# instances verified IPOPT solves reach 101 (manual), 114 (constructive), 335 (neighbour, p99 211):
# a capped route loses such a candidate, and on those 400 lost no verified success (BENCHMARKS.md)
ITERATION_CAP = 150
UNO_ITERATION_CAP = 60
MPCC_STRATEGIES: dict[str, str] = {
    "ipopt": "IPOPT alone (casadi + MUMPS), the paper's rows",
    "uno": "Uno (filtersqp preset) alone: fast, verifies less",
    "uno_then_ipopt": "Uno first; IPOPT from the same guess when verify rejects Uno's placement",
    "uno_then_ipopt_status": "Uno first; IPOPT from the same guess when Uno does not claim success",
    "uno_then_ipopt_capped": f"uno_then_ipopt with both backends capped at {ITERATION_CAP} iterations",
    "uno_rounds_then_ipopt": "Uno over every candidate first; IPOPT over them only if Uno had none verified",
    "uno_rounds_then_ipopt_capped": f"uno_rounds_then_ipopt, both capped at {ITERATION_CAP} iterations",
}
PAPER_STRATEGY = "ipopt"  # the paper's rows (mpcc_zero, mpcc_manual, knn_mpcc) keep IPOPT
# our methods' defaults, measured side by side in benchmarks/mpcc_strategies.py (BENCHMARKS.md):
FAST_STRATEGY = "uno_then_ipopt_capped"  # one candidate (mpcc_constructive)
FAST_STRATEGY_TOP_K = "uno_rounds_then_ipopt_capped"  # a learner's top k (knn_mpcc_fast)
# bc_mpcc keeps "ipopt": from behaviour cloning's regressed x Uno is slower, not faster (60 test
# instances: verified 46 / 46 / 44 / 44, median 101 / 182 / 188 / 139 ms for ipopt / uno_then_ipopt /
# uno_rounds_then_ipopt_capped / uno_then_ipopt_capped)


def check_strategy(strategy: str) -> str:
    if strategy not in MPCC_STRATEGIES:
        raise ValueError(f"unknown MPCC strategy {strategy!r}; known: {sorted(MPCC_STRATEGIES)}")
    return strategy


def mpcc_solver(strategy: str = PAPER_STRATEGY) -> Cascade:
    """The MPCC as the named strategy: a :class:`Cascade` of MPCC leaves (one leaf for ``ipopt``)."""
    from solvers.mpcc import MPCCSettings, MPCCSolver

    check_strategy(strategy)
    cap = ITERATION_CAP if strategy.endswith("_capped") else MPCCSettings().max_iter
    ipopt = MPCCSolver(MPCCSettings(max_iter=cap)) if strategy != "uno" else None
    uno_cap = UNO_ITERATION_CAP if strategy.endswith("_capped") else MPCCSettings().max_iter
    uno = MPCCSolver(MPCCSettings(plugin="uno", max_iter=uno_cap)) if strategy != "ipopt" else None
    leaves = [leaf for leaf in (uno, ipopt) if leaf is not None]
    return Cascade(leaves, reject="status" if strategy.endswith("_status") else "verify", name=strategy)


def mpcc_policy(strategy: str, shelf: Any, **policy: Any) -> SolverPolicy:
    """A SolverPolicy over the MPCC as ``strategy``: one cascade per candidate, or (``uno_rounds_*``)
    a round of Uno over every candidate, then a round of IPOPT over them (``SolverPolicy.then``)."""
    if check_strategy(strategy).startswith("uno_rounds"):
        both = mpcc_solver(strategy.replace("uno_rounds", "uno"))
        uno, ipopt = (Cascade([leaf], name=strategy) for leaf in both.leaves)
        return SolverPolicy(uno, shelf=shelf, then=(ipopt,), **policy)
    return SolverPolicy(mpcc_solver(strategy), shelf=shelf, **policy)


# ---- factories ----
def _mpcc(strategy: str = PAPER_STRATEGY) -> Any:
    return mpcc_solver(strategy)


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
    """ADMM of formulation.md §7 from the manual guess; ``finish``: ours, the fixed-mode NLP solve
    when the loop stops unconverged (solvers/admm.py; None: with the physical rows only)."""
    from solvers.admm import ADMMSettings, ADMMSolver

    return SolverPolicy(ADMMSolver(ADMMSettings(finish=finish)), guess="manual", shelf=shelf_for(n_books))


def admm_finish(*, n_books: int, data: Any = None, learner: Any = None) -> SolverPolicy:
    return admm(n_books=n_books, finish=True)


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
        _mpcc() if start == "mpcc" else None,
        start,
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


def knn_mpcc(
    *, n_books: int, data: Any = None, learner: Any, k: int = 3, mpcc_strategy: str = PAPER_STRATEGY
) -> SolverPolicy:
    return mpcc_policy(mpcc_strategy, shelf_for(n_books), proposer=learner, k=k)


def knn_learner_duals() -> Any:
    from learners.knn import KNNConfig, KNNProposer

    return KNNProposer(KNNConfig(target="x", duals=True))


def knn_mpcc_fast(
    *, n_books: int, data: Any = None, learner: Any, k: int = 3, mpcc_strategy: str = FAST_STRATEGY_TOP_K
) -> SolverPolicy:
    """The neighbours' stored primal-dual solutions (x, lam_x, lam_g) as MPCC starts, fast strategy."""
    return mpcc_policy(mpcc_strategy, shelf_for(n_books), proposer=learner, k=k)


def miqp_from_learner(*, n_books: int, data: Any = None, learner: Any, k: int = 10) -> SolverPolicy:
    """A binary-vector learner's top k into the pinned QP (knn_miqp, coco_miqp)."""
    return SolverPolicy(_pinned_qp(), proposer=learner, k=k, shelf=shelf_for(n_books))


def knn_miqp_polish(*, n_books: int, data: Any = None, learner: Any, k: int = 10) -> SolverPolicy:
    from solvers.polish import ExactPolisher

    return SolverPolicy(
        Chained(_pinned_qp(), ExactPolisher()), proposer=learner, k=k, shelf=shelf_for(n_books)
    )


def bc_mpcc(
    *, n_books: int, data: Any = None, learner: Any, k: int = 3, mpcc_strategy: str = PAPER_STRATEGY
) -> SolverPolicy:
    return mpcc_policy(mpcc_strategy, shelf_for(n_books), proposer=learner, k=k)


def bc_direct(*, n_books: int, data: Any = None, learner: Any) -> SolverPolicy:
    from solvers.readout import ReadoutSolver

    return SolverPolicy(ReadoutSolver(), proposer=learner, k=1, shelf=shelf_for(n_books))


# ---- the verified routes (ours): exact re-solve, verify each candidate, constructive fallback ----
def _exact(max_iter: int | None = 30) -> Any:
    from solvers.exact import ExactResolver, ExactResolveSettings

    # a cap of 30 PIQP iterations: feasible re-solves converge in <= 22, so the cap only bounds the
    # time an infeasible candidate costs (benchmarks/exact_resolve.py)
    return ExactResolver(ExactResolveSettings(max_iter=max_iter))


def _pinned_then_exact(pinned: tuple[str, ...]) -> Chained:
    """The pinned QP (``pinned`` bit groups; the rest of its cells free), then the exact re-solve."""
    from solvers.pinned_qp import PinnedQP, PinnedQPSettings

    return Chained(PinnedQP(PinnedQPSettings(pinned=pinned)), _exact())


def _constructive() -> Any:
    from solvers.constructive import ConstructiveSolver

    return ConstructiveSolver()


class FromConstructive:
    """``solver`` started from the constructive placement, whatever guess it is handed (a fallback stage)."""

    def __init__(self, solver: Any) -> None:
        self.solver = solver

    def solve(self, instance: Instance, guess: Any = None, trial: int = 1) -> SolveResult:
        from solvers.constructive import constructive_placement

        start = constructive_placement(instance)
        if start is None:
            return SolveResult(False, None, None, "no constructive placement to start from", trials=trial)
        return self.solver.solve(instance, start, trial=trial)


def _fallbacks(mpcc_step: bool) -> list[Any]:
    """The last resorts of the verified routes: optionally an MPCC from the constructive placement,
    then the constructive placement itself (it succeeds on every generated instance)."""
    return ([FromConstructive(_mpcc())] if mpcc_step else []) + [_constructive()]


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
    return SolverPolicy(
        _exact(),
        proposer=learner,
        k=k,
        shelf=shelf_for(n_books),
        fallback=_fallbacks(mpcc_step) if fallback else None,
        rank_first=rank_first,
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
    return SolverPolicy(
        _pinned_then_exact(tuple(pinned)),
        proposer=learner,
        k=k,
        shelf=shelf_for(n_books),
        fallback=_fallbacks(mpcc_step) if fallback else None,
        rank_first=rank_first,
    )


def miqp_full_exact(
    *, n_books: int, data: Any = None, learner: Any = None, time_limit: float = 60.0
) -> SolverPolicy:
    """The full MIQP (MPCC start), then the exact re-solve from its McCormick point."""
    from solvers.miqp import MIQPSettings, MIQPSolver
    from solvers.pinned_qp import PinnedQP

    started = StartedMIQP(MIQPSolver(MIQPSettings(time_limit=time_limit)), PinnedQP(), _mpcc())
    return SolverPolicy(Chained(started, _exact()), guess="manual", shelf=shelf_for(n_books))


@dataclass(frozen=True)
class StoredSolution:
    """A training row's stored continuous solution x, proposed beside binary vectors (re-solved exactly)."""

    x: np.ndarray


class BitsOrSolution:
    """A candidate by its kind: a binary vector to ``bits`` (pinned QP → exact re-solve), a
    :class:`StoredSolution` to ``solution`` (the exact re-solve from its x)."""

    def __init__(self, bits: Any, solution: Any) -> None:
        self.bits, self.solution = bits, solution

    def solve(self, instance: Instance, guess: Any, trial: int = 1) -> SolveResult:
        if isinstance(guess, StoredSolution):
            return self.solution.solve(instance, guess.x, trial=trial)
        return self.bits.solve(instance, guess, trial=trial)


class MembersWithSolutions:
    """CoCo's proposed training rows (``propose_from="nearest"``, ``keep_x``) as mixed candidates: the
    binary vectors of the first ``head_bits`` rows, the stored solutions of the first ``n_solutions``,
    then the binary vectors of the rest; ``k`` candidates in all."""

    def __init__(self, coco: Any, head_bits: int = 3, n_solutions: int = 5) -> None:
        if getattr(coco, "member_x_", None) is None:
            raise ValueError(
                "MembersWithSolutions needs a fitted CoCo learner with CoCoConfig(propose_from='nearest', "
                "keep_x=True): it proposes its members' stored solutions"
            )
        if not (
            isinstance(head_bits, int)
            and isinstance(n_solutions, int)
            and head_bits >= 0
            and n_solutions >= 0
        ):
            raise ValueError("MembersWithSolutions.head_bits and n_solutions must be ints >= 0")
        self.coco, self.head_bits, self.n_solutions = coco, head_bits, n_solutions

    def fit(self, data: Any) -> MembersWithSolutions:
        self.coco.fit(data)
        return self

    def propose(self, theta: Any, k: int) -> list[Any]:
        n_bits = max(1, k - self.n_solutions)
        rows = self.coco.propose_rows(theta, n_bits)
        bits = [self.coco.member_bits_[r].copy() for r in rows]
        solutions = [StoredSolution(self.coco.member_x_[r].copy()) for r in rows[: self.n_solutions]]
        return (bits[: self.head_bits] + solutions + bits[self.head_bits :])[:k]


def coco_miqp_exact(
    *,
    n_books: int,
    data: Any = None,
    learner: Any,
    k: int = 25,
    head_bits: int = 3,
    n_solutions: int = 5,
    mpcc_step: bool = True,
    fallback: bool = True,
) -> SolverPolicy:
    """CoCo over modes, each class's nearest training row: the binary vectors of the first
    ``head_bits`` rows (pinned QP, cells free → exact re-solve) and the stored solutions of the first
    ``n_solutions`` (exact re-solve) are solved first and verified cheapest first, then the other
    rows' binary vectors in CoCo's order (``k`` candidates in all, 20 binary vectors by default);
    then an MPCC from the constructive placement and the constructive placement itself.

    The levers, measured (BENCHMARKS.md, "coco_miqp_exact's levers"): mode classes with nearest
    rows instead of 66-bit classes (mean cost at 100 training instances 780 → ≈ 400), the first 3
    verified cheapest first, and the stored solutions beside them (≈ 400 → ≈ 285).
    """
    return SolverPolicy(
        BitsOrSolution(_pinned_then_exact(("modes", "theta", "a")), _exact()),
        proposer=MembersWithSolutions(learner, head_bits, n_solutions),
        k=k,
        shelf=shelf_for(n_books),
        fallback=_fallbacks(mpcc_step) if fallback else None,
        rank_first=head_bits + n_solutions,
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


_HERE = "policies.pipelines"


def _entry(name: str, factory: str, description: str, **fields: Any) -> dict[str, Any]:
    learner = fields.pop("learner", None)
    return dict(
        name=name,
        factory=factory if ":" in factory else f"{_HERE}:{factory}",
        description=description,
        learner=None if learner is None else f"{_HERE}:{learner}",
        needs_data=learner is not None,
        **fields,
    )


# the registry reads these (with the paper's figures) the first time it is asked for a name
BUILTINS: list[dict[str, Any]] = [
    _entry("constructive", "constructive",
           "rule-based baseline: the in-hand book upright in the widest gap, else all upright",
           solver="rule"),
    _entry("mpcc_zero", "mpcc_zero", "MPCC (casadi + IPOPT) from the all-zero guess, the paper's",
           solver="IPOPT"),
    _entry("mpcc_manual", "mpcc_manual", "MPCC from the before-scene, the paper's manual guess",
           solver="IPOPT", needs_before_scene=True),
    _entry("mpcc_constructive", "mpcc_constructive",
           "MPCC from the constructive placement (ours; Θ only): Uno, then capped IPOPT if verify rejects",
           solver="Uno+IPOPT"),
    _entry("admm", "admm", "ADMM between a SCIP MIQP block and an IPOPT NLP block, manual guess",
           solver="SCIP+IPOPT", needs_before_scene=True),
    _entry("admm_finish", "admm_finish",
           "ADMM, then its NLP block with the modes fixed when the loop stops unconverged (ours)",
           solver="SCIP+IPOPT", needs_before_scene=True),
    # its module builds on this one's factories, so the entry names it by path (no import circle)
    _entry("best_of_starts", "policies.best_of:best_of_starts",
           "every label start (manual MPCC, constructive MPCC, exact re-solve), the cheapest verified (ours)",
           solver="IPOPT+Uno+PIQP", needs_before_scene=True),
    _entry("bonmin", "bonmin", "the exact MIBLP in casadi's Bonmin (B-BB), manual guess",
           solver="Bonmin", needs_before_scene=True),
    _entry("miqp_full", "miqp_full", "the piecewise-McCormick MIQP solved whole by SCIP (60 s, MPCC start)",
           solver="SCIP", needs_before_scene=True),
    _entry("knn_mpcc", "knn_mpcc", "KNN in scaled Θ, the neighbours' solutions as MPCC warm starts, top 3",
           learner="knn_learner_x", solver="IPOPT"),
    _entry("knn_mpcc_fast", "knn_mpcc_fast",
           "KNN's top 3 stored x + multipliers as primal-dual starts; Uno on them, then capped IPOPT, ours",
           learner="knn_learner_duals", solver="Uno+IPOPT"),
    _entry("knn_miqp", "miqp_from_learner", "KNN, the neighbours' 130-bit vectors into the pinned QP, top 10",
           learner="knn_learner_binaries", solver="pinned QP"),
    _entry("knn_miqp_polish", "knn_miqp_polish", "knn_miqp, then an exact IPOPT polish, modes fixed (ours)",
           learner="knn_learner_binaries", solver="PIQP+IPOPT"),
    _entry("bc_mpcc", "bc_mpcc", "behaviour cloning (3-member ensemble) as MPCC warm starts, top 3 (ours)",
           learner="bc_learner", solver="IPOPT", cache="bc"),
    _entry("bc_direct", "bc_direct", "behaviour cloning's regressed poses as the placement, no solver (ours)",
           learner="bc_learner", solver="none", cache="bc"),
    _entry("coco_miqp", "miqp_from_learner", "CoCo classifier (the paper's 10 000 units), top 10, pinned QP",
           learner="coco_learner", solver="pinned QP", cache="coco"),
    _entry("coco_miqp_small", "miqp_from_learner", "CoCo with 1000 hidden units, top 10, pinned QP (ours)",
           learner="coco_small_learner", solver="pinned QP", cache="coco_small"),
    _entry("knn_exact", "knn_exact",
           "KNN's top 20 stored solutions re-solved exactly, cheapest of first 3 verified, fallback (ours)",
           learner="knn_learner_x", solver="PIQP"),
    _entry("knn_exact_cheapest", "knn_exact_cheapest",
           "knn_exact with all 20 re-solves ranked: the cheapest verified neighbour (ours)",
           learner="knn_learner_x", solver="PIQP"),
    _entry("knn_miqp_exact", "miqp_exact",
           "KNN's top 20 bit vectors → pinned QP (cells free) → exact re-solve → verify → fallback (ours)",
           learner="knn_learner_binaries", solver="PIQP"),
    _entry("coco_miqp_exact", "coco_miqp_exact",
           "CoCo over modes (1000 units), each class's nearest row: its bits → pinned QP → exact re-solve, "
           "first 5 also from its stored x; cheapest first of 8, fallback (ours)",
           learner="coco_exact_learner", solver="PIQP", cache="coco_exact_modes"),
    _entry("miqp_full_exact", "miqp_full_exact", "miqp_full, then the exact re-solve from its point (ours)",
           solver="SCIP+PIQP", needs_before_scene=True),
]  # fmt: skip

BUILTINS = [{**entry, **TABLE_I.get(entry["name"], {})} for entry in BUILTINS]
