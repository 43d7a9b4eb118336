"""Piecewise-McCormick MIQP of the book placement MIBLP (formulation.md §5), and the exact MIBLP.

Variables: x of :mod:`solvers.model` (poses, rotations, vertices, separating lines, mode binaries
z), plus one σ per square monomial (r00², r10², a_{j,d}²), one ω per product a_{j,d}·v_{b,k,d}
(96 for N = 3) with its corner weights λ (4 per cell of its 8 × 4 grid), and the log-encoded
section bits (plain binary, LSB first, one code per gridded scalar, shared; §5.3–§5.4):
z (18) | θ bits per book (12) | a0 bits per pair (18) | a1 bits per pair (18) | v bits (64) = 130.
Objective: f(x; Θ) of §4 (convex quadratic, exact). Constraints: the rows A–L of
:mod:`solvers.model`, evaluated on a small polynomial type so every bilinear monomial is found
and replaced: squares by the selected section's chord σ = (l + u)ξ − lu (big-M per section),
products by the disaggregated corner-λ hull of the selected cell (Σλ = 1, (a, v, ω) = Σλ·corner,
Σ_{λ ∈ cell} λ ≥ 1 − Σ_t(1 − ℓ_t), the same set as §5.3's Σ_{λ ∉ cell} λ ≤ Σ_t(1 − ℓ_t) given Σλ = 1,
with 4 terms a row instead of 124). B and D are bounds. Backend: SCIP through pyscipopt (the
objective enters as t ≥ f, min t; SCIP's NLP is disabled, see MIQPSettings). Warm start (measured,
benchmarks/miqp_results.md): without one SCIP found no feasible point in 60 s on 4/4 instances; a
pinned-QP result for a binary vector is completed into a full MIQP start, bare bits are a partial
start. Which bits (the MPCC's solution, the before-scene) is the composition layer's choice
(:mod:`bookplace.policies`); this solver builds no other. :func:`solve_exact_miblp` offers the exact MIBLP
(nonconvex quadratic rows, no approximation) to SCIP for a certified global bound.

SCIP options (forwarded verbatim through ``scip_params``): ``"limits/time"``, ``"limits/gap"``,
``"parallel/maxnthreads"``, ``"randomization/randomseedshift"``, ``"numerics/feastol"``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from bookshelf_env.instance import Instance
from solvers.model import FAMILIES, BookshelfModel, ModelConfig, worst_violation
from solvers.relaxation import (
    BinaryLayout,
    GridConfig,
    Poly,
    bilinear_monomials,
    chord,
    corner_weights,
    poly_rows,
)
from solvers.result import SolverError, SolveResult


# ---- settings and the SCIP model ----
def _add_row(m: Any, expr: Any, lb: float, ub: float, name: str) -> None:
    """Add ``lb ≤ expr ≤ ub`` to a SCIP model: one equality, or the finite sides as inequalities."""
    if lb == ub:
        m.addCons(expr == lb, name=name)
        return
    if lb > -np.inf:
        m.addCons(expr >= lb, name=f"{name}:lb")
    if ub < np.inf:
        m.addCons(expr <= ub, name=f"{name}:ub")


@dataclass(frozen=True)
class MIQPSettings:
    """Settings of :class:`MIQPSolver` (and of :func:`solve_exact_miblp`)."""

    time_limit: float = 60.0  # s, SCIP wall clock
    gap: float = 1e-2  # relative MIP gap (the paper's Gurobi MIPGap)
    threads: int = 1  # SCIP parallel/maxnthreads (SCIP itself is mostly single-threaded)
    seed: int = 0  # SCIP randomization/randomseedshift
    verbose: bool = False
    scip_params: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim

    def __post_init__(self) -> None:
        if not np.isfinite(self.time_limit) or self.time_limit <= 0:
            raise ValueError(f"MIQPSettings.time_limit must be positive seconds, got {self.time_limit!r}")
        if not np.isfinite(self.gap) or not 0 <= self.gap < 1:
            raise ValueError(f"MIQPSettings.gap must be in [0, 1), got {self.gap!r}")
        if not isinstance(self.threads, int) or self.threads < 1:
            raise ValueError(f"MIQPSettings.threads must be an int >= 1, got {self.threads!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"MIQPSettings.seed must be an int >= 0, got {self.seed!r}")
        if not isinstance(self.scip_params, Mapping):
            raise ValueError(f"MIQPSettings.scip_params must be a mapping, got {type(self.scip_params)}")


def _scip_model(settings: MIQPSettings):
    import pyscipopt

    m = pyscipopt.Model()
    if not settings.verbose:
        m.hideOutput()
    m.setParam("limits/time", float(settings.time_limit))
    m.setParam("limits/gap", float(settings.gap))
    m.setParam("parallel/maxnthreads", int(settings.threads))
    m.setParam("randomization/randomseedshift", int(settings.seed))
    m.setParam("heuristics/completesol/maxunknownrate", 1.0)  # a binaries-only start is completed
    # SCIP's NLP (its bundled IPOPT) is off: the MIQP's one convex quadratic row is handled by cuts,
    # and with casadi's IPOPT loaded in the same process we saw heap corruption ("corrupted size vs.
    # prev_size") twice in runs that used both, none since with the NLP disabled
    m.setParam("nlp/disable", True)
    for k, v in settings.scip_params.items():
        m.setParam(k, v)
    return m


def _add_x(m, model: BookshelfModel) -> list:
    lay = model.layout
    lb, ub = model.bounds()
    xs = []
    for i, name in enumerate(lay.names):
        vtype = "B" if i >= lay.z_start else "C"
        xs.append(m.addVar(name=name, vtype=vtype, lb=float(lb[i]), ub=float(ub[i])))
    return xs


def _add_objective(m, model: BookshelfModel, xs: list, theta: np.ndarray):
    """min t with t ≥ f(x; Θ) (SCIP objectives are linear)."""
    import pyscipopt

    f = model.objective([Poly.var(i) for i in range(len(xs))], theta).clean()
    t = m.addVar(name="objective", lb=None, ub=None)
    expr = pyscipopt.quicksum(c * _monomial(xs, k) for k, c in f.items() if k) + f.get((), 0.0)
    m.addCons(expr <= t, name="epigraph")
    m.setObjective(t, "minimize")
    return t


def _monomial(xs: list, key: tuple[int, ...]):
    out = 1.0
    for i in key:
        out = out * xs[i]
    return out


def _status(m) -> str:
    return str(m.getStatus())


@dataclass
class _MIQPHandles:
    """A built SCIP model and the variables the start and the result need."""

    m: Any
    xs: list
    bits: list
    sigma: dict
    omega: dict
    lambdas: dict
    t: Any
    model: BookshelfModel
    layout: BinaryLayout


class MIQPSolver:
    """The full piecewise-McCormick MIQP (§5) solved whole by SCIP; ``solve(instance) -> SolveResult``.

    ``binaries`` of the result is the 130-vector (§5.4); ``x`` the model solution (McCormick
    point: exact families are violated by a few px, §10.4); ``extras`` has the bounds and gap.
    """

    def __init__(
        self,
        settings: MIQPSettings | None = None,
        model_config: ModelConfig | None = None,
        grid: GridConfig | None = None,
    ) -> None:
        self.settings = settings or MIQPSettings()
        self.model_config = model_config or ModelConfig()
        self.grid = grid or GridConfig()

    def model_for(self, instance: Instance) -> BookshelfModel:
        """The MIBLP for the instance's N and shelf."""
        return BookshelfModel.for_instance(instance, self.model_config)

    @cached_property
    def _families(self) -> tuple[str, ...]:
        return tuple(f for f in FAMILIES if f not in ("B", "D"))  # B, D are bounds

    def build(self, instance: Instance):
        """The SCIP model for ``instance`` and handles (xs, bits, layout)."""
        import pyscipopt

        model = self.model_for(instance)
        layout = BinaryLayout(model, self.grid)
        theta = instance.theta
        rows = poly_rows(model, theta, self._families)
        mono = bilinear_monomials(model, layout, rows)
        m = _scip_model(self.settings)
        xs = _add_x(m, model)
        lay = model.layout
        # section bits beyond z (the z are the model's own binaries)
        bits = list(xs[lay.z_start : lay.n_vars])
        bits += [m.addVar(name=f"bit{i}", vtype="B") for i in range(layout.n_z, layout.n_bits)]

        def off(group: int, q: int):
            """Σ_t (1 − ℓ_t): 0 iff section q of the group is selected."""
            return pyscipopt.quicksum(
                (1 - bits[i]) if want else bits[i] for i, want in layout.group_literals(group, q)
            )

        lb, ub = model.bounds()
        # ---- squares: chord of the selected section, big-M from the variable bounds ----
        sigma = {}
        for i in mono.squares:
            group, table = layout.var_boxes[i]
            s_hi = max(lb[i] ** 2, ub[i] ** 2)
            s = m.addVar(name=f"sq[{lay.names[i]}]", lb=0.0, ub=s_hi)
            sigma[i] = s
            for q, (lo, hi) in enumerate(table):
                k, b0 = chord(lo, hi)
                big_s = s_hi + abs(k) * max(abs(lb[i]), abs(ub[i])) + abs(b0)
                big_x = max(ub[i] - lo, hi - lb[i], 0.0)
                o = off(group, q)
                m.addCons(s - k * xs[i] - b0 <= big_s * o)  # σ = kξ + b on the section
                m.addCons(s - k * xs[i] - b0 >= -big_s * o)
                if lo > lb[i]:
                    m.addCons(xs[i] >= lo - big_x * o)  # ξ in the section
                if hi < ub[i]:
                    m.addCons(xs[i] <= hi + big_x * o)
        # ---- products: disaggregated corner-λ hull over the 8 × 4 cells ----
        omega, lambdas = {}, {}
        for p, (ia, iv) in enumerate(mono.products):
            ga, ta = layout.var_boxes[ia]
            gv, tv = layout.var_boxes[iv]
            w = m.addVar(name=f"prod{p}", lb=None, ub=None)
            omega[(ia, iv)] = w
            lam_all, sa, sv, sw = [], [], [], []
            lambdas[(ia, iv)] = lam_all
            for qa, (al, ah) in enumerate(ta):
                for qv, (vl, vh) in enumerate(tv):
                    cell = []
                    for ca in (al, ah):
                        for cv in (vl, vh):
                            lam = m.addVar(name=f"lam{p}_{qa}_{qv}", lb=0.0, ub=1.0)
                            cell.append(lam)
                            sa.append(ca * lam)
                            sv.append(cv * lam)
                            sw.append(ca * cv * lam)
                    lam_all += cell
                    # the cell's weights carry all the mass when its literals are all on
                    m.addCons(pyscipopt.quicksum(cell) >= 1 - off(ga, qa) - off(gv, qv))
            m.addCons(pyscipopt.quicksum(lam_all) == 1)
            m.addCons(xs[ia] == pyscipopt.quicksum(sa))
            m.addCons(xs[iv] == pyscipopt.quicksum(sv))
            m.addCons(w == pyscipopt.quicksum(sw))
        # ---- the model's rows A, C, E–L with monomials replaced ----
        for fam, label, terms, rlb, rub, _ in rows:
            expr = 0.0
            for key, c in terms.items():
                if len(key) == 0:
                    expr = expr + c
                elif len(key) == 1:
                    expr = expr + c * xs[key[0]]
                elif key[0] == key[1]:
                    expr = expr + c * sigma[key[0]]
                else:
                    pk = key if key in omega else (key[1], key[0])
                    expr = expr + c * omega[pk]
            _add_row(m, expr, rlb, rub, f"{fam}:{label}")
        t = _add_objective(m, model, xs, theta)
        return _MIQPHandles(m, xs, bits, sigma, omega, lambdas, t, model, layout)

    def _start(self, h: _MIQPHandles, bits: np.ndarray, qp: SolveResult | None) -> str:
        """Give SCIP a start: a pinned QP's full point when it is found, else the binaries alone."""
        m = h.m
        if qp is not None and qp.found and "relaxation" in qp.extras:
            squares, sigma_val, products, omega_val = qp.extras["relaxation"]()
            sol = m.createSol()
            for i, var in enumerate(h.xs):
                m.setSolVal(sol, var, float(qp.x[i]))
            for i, value in zip(squares, sigma_val, strict=True):
                m.setSolVal(sol, h.sigma[i], float(value))
            qsec = h.layout.sections(bits)
            nv_sec = self.grid.v_sections
            for (ia, iv), w in zip(products, omega_val, strict=True):
                ta, tv = h.layout.var_boxes[ia][1], h.layout.var_boxes[iv][1]
                qa, qv = qsec[h.layout.var_boxes[ia][0]], qsec[h.layout.var_boxes[iv][0]]
                (al, ah), (vl, vh) = ta[qa], tv[qv]
                lam = corner_weights(qp.x[ia], qp.x[iv], w, al, ah, vl, vh)
                cell = qa * nv_sec + qv
                corners = h.lambdas[(ia, iv)]
                for c in range(4):
                    m.setSolVal(sol, corners[4 * cell + c], float(lam[c]))
                m.setSolVal(sol, h.omega[(ia, iv)], float(w))
            for var, value in zip(h.bits, bits, strict=True):
                m.setSolVal(sol, var, float(value))
            m.setSolVal(sol, h.t, float(qp.objective))
            if m.addSol(sol, free=True):
                return "full"
        sol = m.createPartialSol()
        for var, value in zip(h.bits, bits, strict=True):
            m.setSolVal(sol, var, float(value))
        m.addSol(sol)
        return "partial"

    def solve(
        self, instance: Instance, guess: Any = None, trial: int = 1, time_limit: float | None = None
    ) -> SolveResult:
        """Solve the MIQP of ``instance`` from ``guess``; ``time_limit`` (s) caps SCIP for this call
        below ``MIQPSettings.time_limit`` (a caller's whole-call budget: what it has left).

        ``guess``: None (no start: SCIP alone rarely finds a point in 60 s), a 130-vector of bits (a
        partial start), or the :class:`SolveResult` of :class:`solvers.pinned_qp.PinnedQP` for such a
        vector, whose relaxation point completes the bits into a full start (the fast route, measured
        in benchmarks/miqp_results.md). Where the start comes from is the caller's choice
        (:mod:`bookplace.policies` maps the MPCC's solution to bits and runs the pinned QP first).
        """
        start = time.perf_counter()
        h = self.build(instance)
        qp = guess if isinstance(guess, SolveResult) else None
        start_bits = None
        if qp is not None:
            start_bits = qp.binaries
        elif guess is not None:
            start_bits = np.asarray(guess)
        if start_bits is not None:
            start_bits = np.asarray(start_bits, dtype=int)
            if start_bits.shape != (h.layout.n_bits,):
                raise ValueError(
                    f"a MIQP start must be a {h.layout.n_bits}-vector of bits, got {start_bits.shape}"
                )
        start_kind = "none" if start_bits is None else self._start(h, start_bits, qp)
        build_time = time.perf_counter() - start
        limit = self.settings.time_limit if time_limit is None else min(self.settings.time_limit, time_limit)
        h.m.setParam("limits/time", max(float(limit) - build_time, 0.01))  # the build counts too
        try:
            h.m.optimize()
        except Exception as e:  # pyscipopt raises plain Exception subclasses; wrap every one
            raise SolverError(f"SCIP failed on the MIQP ({type(e).__name__}: {e})") from e
        res = _scip_result(h.m, h.xs, h.model, instance, start, build_time, trial, bits=h.bits)
        res.extras["start"] = start_kind
        return res


def _scip_result(
    m,
    xs,
    model: BookshelfModel,
    instance: Instance,
    start: float,
    build_time: float,
    trial: int,
    bits: list | None,
) -> SolveResult:
    status = _status(m)
    extras = {
        "build_time": build_time,
        "primal_bound": float(m.getPrimalbound()),
        "dual_bound": float(m.getDualbound()),
        "gap": float(m.getGap()),
        "nodes": int(m.getNNodes()),
    }
    solver_time = float(m.getSolvingTime())
    if m.getNSols() == 0:
        return SolveResult(
            False,
            None,
            None,
            status,
            trials=trial,
            wall_time=time.perf_counter() - start,
            solver_time=solver_time,
            extras=extras,
        )
    sol = m.getBestSol()
    x = np.array([m.getSolVal(sol, v) for v in xs])
    lay = model.layout
    x[lay.z_slice] = np.rint(np.clip(x[lay.z_slice], 0, 1))
    binaries = None
    if bits is not None:
        binaries = np.rint(np.clip([m.getSolVal(sol, v) for v in bits], 0, 1)).astype(np.int8)
    violations = model.max_violation(x, instance.theta)
    return SolveResult(
        found=True,
        placement=model.placement(x),
        objective=float(model.objective(x, instance.theta)),
        status=status,
        trials=trial,
        wall_time=time.perf_counter() - start,
        solver_time=solver_time,
        binaries=binaries,
        x=x,
        max_violation=worst_violation(violations),
        violations=violations,
        extras=extras,
    )


def solve_exact_miblp(
    instance: Instance,
    settings: MIQPSettings | None = None,
    model_config: ModelConfig | None = None,
    start: np.ndarray | None = None,
) -> SolveResult:
    """The exact MIBLP (nonconvex quadratic rows A–L, no McCormick) solved globally by SCIP.

    ``extras`` carries ``primal_bound``, ``dual_bound`` (a certified lower bound on f) and ``gap``,
    and with a ``start``, ``start_accepted`` (whether SCIP's check of it passed).
    ``start``: an optional model x (e.g. an MPCC solution) given to SCIP as a starting solution.
    """
    settings = settings or MIQPSettings()
    t0 = time.perf_counter()
    model = MIQPSolver(settings, model_config).model_for(instance)
    theta = instance.theta
    m = _scip_model(settings)
    xs = _add_x(m, model)
    for fam, label, terms, rlb, rub, _ in poly_rows(
        model, theta, tuple(f for f in FAMILIES if f not in ("B", "D"))
    ):
        expr = 0.0
        for key, c in terms.items():
            expr = expr + c * _monomial(xs, key)
        _add_row(m, expr, rlb, rub, f"{fam}:{label}")
    t = _add_objective(m, model, xs, theta)
    if start is not None:
        start = np.asarray(start, dtype=float)
        sol = m.createSol()
        for var, value in zip(xs, start, strict=True):
            m.setSolVal(sol, var, float(value))
        m.setSolVal(sol, t, float(model.objective(start, theta)))
        accepted = m.addSol(sol, free=True)  # SCIP checks it; a start that fails its check is dropped
    build_time = time.perf_counter() - t0
    m.optimize()
    res = _scip_result(m, xs, model, instance, t0, build_time, 1, bits=None)
    if start is not None:
        res.extras["start_accepted"] = bool(accepted)
    return res
