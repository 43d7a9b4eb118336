"""Composite solvers and proposers: leaves of :mod:`solvers` and learners of :mod:`learners` chained,
cascaded or mixed (a solver never builds another; the composition is here).

Every composite lists what it is made of in ``parts()``; :func:`solver_leaves`, the one walk over a
policy's leaves (the model profile ``make_policy(model=)``, the settings in a run's identity),
follows ``parts()`` and nothing else: a composite without it hides its leaves.

- :class:`Chained`: a second solver started from the first one's solution vector (the pinned QP
  then the exact re-solve, or the exact IPOPT polish with the modes fixed);
- :class:`Cascade`: leaves tried in order on the same guess until one's point is not rejected (the
  MPCC strategies: Uno first, IPOPT when verify rejects Uno's placement);
- :class:`StartedMIQP`: the full MIQP started from the MPCC's solution, mapped to binaries and
  completed by the pinned QP into a full MIQP start (without a start SCIP found nothing in 60 s);
- :class:`FromConstructive`: a solver started from the constructive placement (a fallback stage);
- :class:`BitsOrSolution` and :class:`MembersWithSolutions`: CoCo's proposed rows as mixed
  candidates (binary vectors and stored solutions), each to its own solver.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, is_dataclass, replace
from typing import Any

import numpy as np

from bookshelf_env.instance import Instance
from solvers.result import SolveResult


class Chained:
    """``second`` started from ``first``'s solution vector x; the second's result is the answer.

    When ``first`` finds nothing, its result is returned. ``found`` is the second's claim, the first
    result rides along in ``extras["first"]``, times add up both steps.
    """

    def __init__(self, first: Any, second: Any) -> None:
        self.first, self.second = first, second

    def parts(self) -> tuple[Any, ...]:
        return (self.first, self.second)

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

    def parts(self) -> tuple[Any, ...]:
        return tuple(self.leaves)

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
    ``time_limit`` (s) bounds the whole call: SCIP gets what the start left of it, less a margin for
    reading its answer back (None: SCIP's own limit only).
    """

    MARGIN = 0.1  # s kept back from SCIP's share for its answer, measured ≤ 0.05 s on the N = 3 MIQP

    def __init__(
        self, miqp: Any, pinned: Any, mpcc: Any = None, start: str = "mpcc", time_limit: float | None = None
    ) -> None:
        if start not in ("mpcc", "guess", "none"):
            raise ValueError(f"StartedMIQP.start must be 'mpcc', 'guess' or 'none', got {start!r}")
        if start == "mpcc" and mpcc is None:
            raise ValueError("StartedMIQP with start='mpcc' needs an MPCC solver")
        if time_limit is not None and not (isinstance(time_limit, int | float) and time_limit > 0):
            raise ValueError(f"StartedMIQP.time_limit must be None or positive seconds, got {time_limit!r}")
        self.miqp, self.pinned, self.mpcc, self.start = miqp, pinned, mpcc, start
        self.time_limit = time_limit

    def parts(self) -> tuple[Any, ...]:
        return tuple(p for p in (self.miqp, self.pinned, self.mpcc) if p is not None)

    def solve(self, instance: Instance, guess: Any = "manual", trial: int = 1) -> SolveResult:
        from solvers.guesses import initial_guess_vector

        began = time.perf_counter()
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
        if self.time_limit is None:
            return self.miqp.solve(instance, start, trial=trial)
        left = self.time_limit - (time.perf_counter() - began) - self.MARGIN
        if left <= 0:
            spent = time.perf_counter() - began
            return SolveResult(
                False, None, None, "time limit (spent on the start)", trials=trial, wall_time=spent
            )
        return self.miqp.solve(instance, start, trial=trial, time_limit=left)


class FromConstructive:
    """``solver`` started from the constructive placement, whatever guess it is handed (a fallback stage)."""

    def __init__(self, solver: Any) -> None:
        self.solver = solver

    def parts(self) -> tuple[Any, ...]:
        return (self.solver,)

    def solve(self, instance: Instance, guess: Any = None, trial: int = 1) -> SolveResult:
        from solvers.constructive import constructive_placement

        start = constructive_placement(instance)
        if start is None:
            return SolveResult(False, None, None, "no constructive placement to start from", trials=trial)
        return self.solver.solve(instance, start, trial=trial)


@dataclass(frozen=True)
class StoredSolution:
    """A training row's stored continuous solution x, proposed beside binary vectors (re-solved exactly)."""

    x: np.ndarray


class BitsOrSolution:
    """A candidate by its kind: a binary vector to ``bits`` (pinned QP → exact re-solve), a
    :class:`StoredSolution` to ``solution`` (the exact re-solve from its x)."""

    def __init__(self, bits: Any, solution: Any) -> None:
        self.bits, self.solution = bits, solution

    def parts(self) -> tuple[Any, ...]:
        return (self.bits, self.solution)

    def solve(self, instance: Instance, guess: Any, trial: int = 1) -> SolveResult:
        if isinstance(guess, StoredSolution):
            return self.solution.solve(instance, guess.x, trial=trial)
        return self.bits.solve(instance, guess, trial=trial)


class MembersWithSolutions:
    """CoCo's proposed training rows (``propose_from="nearest"``, ``keep_x``) as mixed candidates: the
    binary vectors of the first ``head_bits`` rows, the stored solutions of the first ``n_solutions``,
    then the binary vectors of the rest; ``k`` candidates in all."""

    def __init__(self, coco: Any, head_bits: int = 3, n_solutions: int = 5) -> None:
        config = getattr(coco, "config", None)
        keeps_x = getattr(config, "propose_from", None) == "nearest" and getattr(config, "keep_x", False)
        if getattr(coco, "member_x_", None) is None and not keeps_x:
            raise ValueError(
                "MembersWithSolutions needs a CoCo learner with CoCoConfig(propose_from='nearest', "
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


class ModeDiverse:
    """A KNN proposer's ``head`` nearest solutions, then up to ``extra`` more from its ``pool``
    nearest: the nearest of each mode pattern (every book's strongest z) the candidates so far lack.

    The first ``head`` candidates are the KNN's own, in its order, so a route answers as with the
    KNN alone whenever one of them verifies. When none does (on shelves unlike the training ones, the
    neighbours share their modes and all fail together), the extra ones try other modes before the
    safety net (BENCHMARKS.md, "Outside the training distribution").
    """

    def __init__(self, knn: Any, n_books: int, head: int = 20, extra: int = 20, pool: int = 200) -> None:
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (head, extra, pool)):
            raise ValueError(
                f"ModeDiverse head, extra and pool must be ints, got {head!r}, {extra!r}, {pool!r}"
            )
        if head < 1 or extra < 0 or pool < head + extra:
            raise ValueError(
                "ModeDiverse needs head >= 1, extra >= 0 and pool >= head + extra, got "
                f"{head}, {extra}, {pool}"
            )
        from solvers.model import Layout

        layout = Layout(int(n_books))
        self.knn, self.head, self.extra, self.pool = knn, head, extra, pool
        self._modes = [
            np.array([layout.z(b, m) for m in layout.modes(b)]) for b in range(layout.n_bodies)
        ]  # each body's z indices in x

    def fit(self, data: Any) -> ModeDiverse:
        self.knn.fit(data)
        return self

    def propose(self, theta: Any, k: int) -> list[Any]:
        pool = self.knn.propose(theta, max(self.pool, k))
        head = pool[: min(self.head, k)]
        if len(pool) <= len(head) or self.extra == 0:
            return head
        x = np.stack(pool)
        patterns = np.stack([x[:, idx].argmax(axis=1) for idx in self._modes], axis=1).astype(np.int8)
        seen = {patterns[i].tobytes() for i in range(len(head))}
        extra: list[Any] = []
        for i in range(len(head), len(pool)):
            key = patterns[i].tobytes()
            if key not in seen:
                seen.add(key)
                extra.append(pool[i])
                if len(extra) == self.extra:
                    break
        return (head + extra)[:k]


def solver_leaves(policy: Any) -> list[Any]:
    """Every solver leaf under ``policy`` (an object with a ``model_config``), each once, in the order
    the composites' ``parts()`` list them; the one walk over a policy's structure (the model profile,
    the settings of a run's identity)."""
    out: list[Any] = []
    seen: set[int] = set()

    def visit(obj: Any) -> None:
        if obj is None or id(obj) in seen:
            return
        seen.add(id(obj))
        if hasattr(obj, "model_config"):
            out.append(obj)
        for part in obj.parts() if hasattr(obj, "parts") else ():
            visit(part)

    visit(policy)
    return out


def structure(policy: Any) -> dict[str, Any]:
    """What decides ``policy``'s answers, as JSON-able data: each node's type, its settings (dataclass
    attributes such as ``settings`` and ``model_config``) and plain parameters (``k``, ``stop_on``,
    ``rank_first``, a guess's name, ...), its proposer's, and its ``parts()`` in order.

    Private attributes (caches), fitted ones (ending in ``_``) and the last result are left out: a
    run's identity holds the structure of a freshly built policy, and its training data apart.
    """

    def node(obj: Any, seen: set[int]) -> dict[str, Any]:
        seen = seen | {id(obj)}
        parts = obj.parts() if hasattr(obj, "parts") else ()
        out: dict[str, Any] = {"type": f"{type(obj).__module__}.{type(obj).__qualname__}"}
        for name, value in sorted(vars(obj).items()):
            if name.startswith("_") or name.endswith("_") or name == "last_result" or id(value) in seen:
                continue
            if is_dataclass(value) and not isinstance(value, type):
                out[name] = asdict(value)
            elif value is None or isinstance(value, _PLAIN):
                out[name] = value
            elif isinstance(value, tuple | list) and all(isinstance(v, _PLAIN) for v in value):
                out[name] = list(value)
            elif _ours(value) and not any(value is p for p in parts):
                out[name] = node(value, seen)
        if parts:
            out["parts"] = [node(p, seen) for p in parts]
        return out

    return node(policy, set())


_PLAIN = (bool, int, float, str)


def _ours(obj: Any) -> bool:
    """An object of the project's own packages (a solver, proposer or composite), not data."""
    top = type(obj).__module__.split(".")[0]
    return top in ("bookplace", "solvers", "learners", "bookshelf_env") and hasattr(obj, "__dict__")
