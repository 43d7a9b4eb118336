"""ADMM between the mixed-integer and the nonlinear block of the MIBLP (formulation.md §7).

Two copies of the solution vector x of :mod:`solvers.model` (poses, rotations, vertices,
separating lines, mode binaries):

- MIQP block (x₁): families A, B, D, G and the linear mode parts H1, I1, J1, K2, K3, L2, L3, z
  binary. No bilinear row (no C, E, F, K1, L1). SCIP through pyscipopt. SCIP objectives are
  linear, so every squared term q·x_k² is an epigraph t_k ≥ x_k² (fixed rows) with objective
  coefficient q on t_k (z² = z for binaries): all that changes between iterations and instances
  is the linear objective, set after ``freeTransform``; Θ enters the rows only through the
  book sizes (A's coefficients, the lying/upright heights), updated with ``chgCoefLinear`` /
  ``chgLhs`` / ``chgRhs``. The SCIP model is built once per (N, shelf).
- NLP block (x₂): families A, C, E, F, H, I, J, K, L with z ∈ [0, 1] continuous and no G (the
  paper's split; ``ADMMSettings.nlp_mode_sums`` adds G's Σz = 1 rows as an option); B and D are
  bounds. IPOPT through casadi ``nlpsol``, built once per (N, shelf) with p = (Θ, target, weights).

Both blocks minimise f(x; Θ) (§4) plus the consensus term, with the scaled dual w and diagonal
weights G = ρ·diag(s²) (s = 1 for px entries, ``unit_scale`` for r, a, ``binary_scale`` for z):

    x₁ ← argmin_{MIQP set} f(x₁) + ||x₁ − x₂ + w||²_G
    x₂ ← argmin_{NLP set}  f(x₂) + ||x₂ − (x₁ + w)||²_G      (IPOPT warm-started at the last x₂)
    w  ← w + x₁ − x₂;   G ← γ G;   w ← w / γ      (growth stops once ρ·γ^k reaches ``rho_max``)

x₂⁰ is the manual guess (§6; or any guess MPCCSolver accepts), w⁰ = 0. The run stops, found
("converged"), when the NLP block solved and the scaled primal residual max_k s_k |x₁,k − x₂,k| is
at most ``tol`` (px): the paper's kind of rule ("converged to a point feasible for both blocks";
the paper gives no tolerances or weights, "tuned"). The defaults (``binary_scale`` 1, no exact-row
check) were chosen on 150 training seeds by the paper's own measure, claimed success
(benchmarks/suites/admm_sweep.py: 100 % claimed, 93.3 % verified, against 70.0 / 68.0 % for the
strict claim). ``exact_tol`` adds a stricter claim: x₂ with z rounded must violate no exact row
A–L by more (the NLP block keeps z continuous, e.g. 0.997, and M(1 − z) relaxes a mode row by
tens of px, so a small residual alone is no proof); :meth:`ADMMSettings.strict` (the method
``admm_strict``, the project's default before) weights z by the big-M and checks the rows within
1e-3. At ``max_iter`` iterations the run returns found=False with status "iteration cap" (or
"stalled" earlier, when the residual has stopped falling: ``stall_iter``). Each iteration (one
MIQP + one NLP) counts as a trial. ``time_limit`` bounds the whole call: no block starts after it,
SCIP gets what is left of it, and IPOPT's cap is at most it (status "time limit"). The placement is
the NLP block's iterate x₂ (``extras["last_placement"]`` when not found).
A block that fails (SCIP error or no incumbent, IPOPT without a finite point) ends the run with
found=False and a status naming the block.

Finish (``ADMMSettings.finish``, ours; by default on exactly when the model's lean contacts are
equalities, ``ModelConfig.lean_support == "contact"`` (the physical profile), so the paper's rows run
the paper's ADMM): when the loop stops without
converging but with an iterate x₂, the NLP block is solved once more with the consensus weight off
and z fixed to x₂'s modes (the largest z of each book), from x₂: the exact MIBLP with those modes.
Its point is the answer when IPOPT solved and the exact rows hold within ``exact_tol`` (status
"finished"). Why: in the paper's split z is continuous in the NLP block, and a mode row gated by z
is relaxed by M·(1 − z), so rows that must hold with equality (the physical model's lean contacts)
are met only as ρ → ∞; with the physical rows the loop ends "stalled" or at the cap with the modes
agreed in 22 of 60 measured runs (benchmarks/admm_results.md, "The finish").

Backend options: ``scip_params`` (e.g. ``"limits/gap"``, ``"numerics/feastol"``) and
``ipopt_options`` (casadi names, e.g. ``"ipopt.tol"``, ``"ipopt.mu_init"``) are forwarded verbatim.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from bookshelf_env.instance import Instance
from solvers.guesses import Guess, initial_guess_vector
from solvers.model import FAMILIES, BookshelfModel, ModelConfig, Row, shelf_key, worst_violation
from solvers.result import SolveResult

MIQP_FAMILIES = ("A", "B", "D", "G")  # whole families in the mixed-integer block
# linear mode parts in the mixed-integer block
MIQP_PARTS = ("H1", "I1", "J1", "K2", "K3", "K5", "L2", "L3", "L5")
NLP_FAMILIES = ("A", "C", "E", "F", "H", "I", "J", "K", "L")  # B, D are bounds; G optional


@dataclass(frozen=True)
class ADMMSettings:
    """Settings of :class:`ADMMSolver` (defaults measured in benchmarks/admm_results.md)."""

    rho: float = 1.0  # initial consensus weight on px entries (f is in px², weight 1)
    gamma: float = 2.0  # weight growth per iteration, G_{k+1} = γ G_k (≥ 1)
    rho_max: float = 1e6  # growth stops at ρ·γ^k = rho_max (SCIP takes objective entries ≥ 1e20 as ∞)
    unit_scale: float = 50.0  # px per unit of r and a (≈ half a book height): their weight is ρ·s²
    # px per unit of z (chosen on training seeds, module docstring); None: the model's big-M for
    # lengths (1e4 with the paper's M), since one unit of z relaxes a mode row by M px (strict())
    binary_scale: float | None = 1.0
    max_iter: int = 20  # iteration cap (1 iteration = 1 MIQP + 1 NLP)
    # stop (found=False, "stalled") when the residual has not fallen by 1% in this many iterations
    stall_iter: int | None = 5
    tol: float = 0.1  # px, stop when max_k s_k |x1_k − x2_k| ≤ tol and the NLP block solved ...
    # with a value, also: x2 with z rounded violates no exact row A–L by more (None: off, the paper's kind)
    exact_tol: float | None = None
    miqp_gap: float = 0.0  # SCIP limits/gap; > 0 lets SCIP stop at the previous incumbent (measured: stalls)
    nlp_mode_sums: bool = False  # add G's Σz = 1 rows to the NLP block (not in the paper's split)
    # unconverged: the NLP block once more with x2's modes fixed (module docstring); None: on with the
    # physical rows' equality lean contacts (lean_support == "contact"), off with the paper's rows
    finish: bool | None = None
    time_limit: float = 60.0  # s, wall clock of a whole solve call: no block starts after it
    miqp_time_limit: float = 10.0  # s per SCIP solve (less when the call's time is running out)
    nlp_time_limit: float = 10.0  # s per IPOPT solve
    nlp_max_iter: int = 1000  # IPOPT iteration cap per solve
    scip_params: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim
    ipopt_options: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim (casadi names)

    @classmethod
    def strict(cls, **overrides: Any) -> ADMMSettings:
        """The strict claim (the project's default before issue 26): the z weight is the big-M and
        convergence also needs the exact rows A–L at rounded z within 1e-3 (method ``admm_strict``)."""
        return cls(**{"binary_scale": None, "exact_tol": 1e-3, **overrides})

    def __post_init__(self) -> None:
        for name in ("rho", "rho_max", "unit_scale", "binary_scale", "tol", "exact_tol", "time_limit",
                     "miqp_time_limit", "nlp_time_limit"):  # fmt: skip
            value = getattr(self, name)
            if value is None and name in ("binary_scale", "exact_tol"):
                continue
            if not _is_number(value) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"ADMMSettings.{name} must be a positive finite number, got {value!r}")
        if self.rho_max < self.rho:
            raise ValueError(f"ADMMSettings.rho_max must be >= rho = {self.rho!r}, got {self.rho_max!r}")
        if not _is_number(self.gamma) or not np.isfinite(self.gamma) or self.gamma < 1:
            raise ValueError(f"ADMMSettings.gamma must be a finite number >= 1, got {self.gamma!r}")
        if not _is_number(self.miqp_gap) or not 0 <= self.miqp_gap < 1:
            raise ValueError(f"ADMMSettings.miqp_gap must be in [0, 1), got {self.miqp_gap!r}")
        for name in ("max_iter", "nlp_max_iter", "stall_iter"):
            value = getattr(self, name)
            if name == "stall_iter" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"ADMMSettings.{name} must be an int >= 1, got {value!r}")
        for name in ("nlp_mode_sums", "finish"):
            if name == "finish" and self.finish is None:
                continue
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"ADMMSettings.{name} must be a bool, got {getattr(self, name)!r}")
        for name in ("scip_params", "ipopt_options"):
            if not isinstance(getattr(self, name), Mapping):
                raise ValueError(f"ADMMSettings.{name} must be a mapping, got {type(getattr(self, name))}")


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def miqp_rows(model: BookshelfModel, x: Any, theta: Any) -> list[Row]:
    """The mixed-integer block's rows: A, G and the linear mode parts (B, D are bounds)."""
    rows = [r for r in model.rows(x, theta, FAMILIES)
            if r.family in MIQP_FAMILIES or r.part in MIQP_PARTS]  # fmt: skip
    assert not any(r.bilinear for r in rows), "the mixed-integer block must be linear in x"
    return [r for r in rows if r.family not in ("B", "D")]


def nlp_rows(model: BookshelfModel, x: Any, theta: Any, mode_sums: bool = False) -> list[Row]:
    """The nonlinear block's rows: A, C, E, F, H–L (and G's Σz = 1 with ``mode_sums``)."""
    return model.rows(x, theta, NLP_FAMILIES + (("G",) if mode_sums else ()))


def consensus_scales(model: BookshelfModel, settings: ADMMSettings) -> np.ndarray:
    """s_k: 1 for px entries, ``unit_scale`` for r and a, ``binary_scale`` for z."""
    lay = model.layout
    s = np.ones(lay.n_vars)
    for i, name in enumerate(lay.names):
        field_name = name.rsplit(".", 1)[1]
        if i >= lay.z_start:
            s[i] = model.big_m_length if settings.binary_scale is None else settings.binary_scale
        elif field_name.startswith("r") or field_name.startswith("a"):
            s[i] = settings.unit_scale
    return s


def _objective_coefficients(model: BookshelfModel) -> ca.Function:
    """Θ -> (quadratic diag, linear) coefficients of f, which is separable: f = Σ q x² + l x."""
    x = ca.SX.sym("x", model.layout.n_vars)
    p = ca.SX.sym("theta", model.theta_size)
    f = model.objective(x, p)
    grad0 = ca.substitute(ca.gradient(f, x), x, ca.DM.zeros(x.shape))
    hess_diag = ca.diag(ca.hessian(f, x)[0]) / 2
    return ca.Function("f_coef", [p], [hess_diag, grad0])


class _MIQPBlock:
    """The SCIP model of the mixed-integer block, built once; re-solved with new Θ and objective."""

    def __init__(self, model: BookshelfModel, settings: ADMMSettings) -> None:
        import pyscipopt
        from pyscipopt.scip import ExprCons

        start = time.perf_counter()
        self.model, lay = model, model.layout
        x = ca.SX.sym("x", lay.n_vars)
        p = ca.SX.sym("theta", model.theta_size)
        rows = miqp_rows(model, x, p)
        g = ca.vertcat(*[r.expr for r in rows])
        jac = ca.jacobian(g, x)
        assert not ca.depends_on(jac, x), "mixed-integer block rows must be linear"
        const = ca.substitute(g, x, ca.DM.zeros(x.shape))
        self.lb = np.array([r.lb for r in rows])
        self.ub = np.array([r.ub for r in rows])
        # structural nonzeros (row, col) of the Jacobian; their values depend on Θ (sizes) only
        sp = jac.sparsity()
        self.rows_idx, self.cols_idx = np.array(sp.get_triplet()[0]), np.array(sp.get_triplet()[1])
        self.coef_fn = ca.Function("miqp_coef", [p], [ca.vertcat(*jac.nonzeros()), const])
        self.f_coef = _objective_coefficients(model)

        m = pyscipopt.Model()
        m.hideOutput()
        self.time_cap = float(settings.miqp_time_limit)
        m.setParam("limits/time", self.time_cap)
        m.setParam("parallel/maxnthreads", 1)
        m.setParam("limits/gap", float(settings.miqp_gap))
        # measured on the block (6 instances × 3 weights, same optima): 0.9 s per solve with SCIP's
        # defaults, 0.3 s without presolving, 0.2 s without presolving and root propagation
        m.setParam("presolving/maxrounds", 0)
        m.setParam("propagating/maxroundsroot", 0)
        # SCIP's own NLP (a bundled IPOPT) is off: the epigraph rows are handled by cuts; solvers/miqp.py
        # saw heap corruption with it on next to casadi's IPOPT in one process
        m.setParam("nlp/disable", True)
        for k, v in settings.scip_params.items():
            m.setParam(k, v)
        lbx, ubx = model.bounds()
        self.lbx, self.ubx = lbx, ubx
        # Entries in no row of the block (the separating lines a, b) decouple: their minimiser is the
        # clipped target, computed in closed form; SCIP holds only the others.
        used = np.zeros(lay.n_vars, dtype=bool)
        used[self.cols_idx] = True
        self.used = np.flatnonzero(used)
        self.free = np.flatnonzero(~used)
        assert np.all(self.free < lay.z_start), "every mode binary appears in a row"
        self.xs = [None] * lay.n_vars
        for i in self.used:
            self.xs[i] = m.addVar(name=lay.names[i], vtype="B" if i >= lay.z_start else "C",
                                  lb=float(lbx[i]), ub=float(ubx[i]))  # fmt: skip
        # ---- epigraphs t_k ≥ x_k² of every continuous entry (consensus and f's squares) ----
        self.cont = [int(i) for i in self.used if i < lay.z_start]
        self.bins = [int(i) for i in self.used if i >= lay.z_start]
        self.ts = {}
        for i in self.cont:
            t = m.addVar(name=f"t[{lay.names[i]}]", lb=0.0, ub=None)
            m.addCons(self.xs[i] * self.xs[i] <= t)
            self.ts[i] = t
        # ---- rows: A (vertices), G (one mode), H1/I1/J1/K2/K3/L2/L3 (linear mode parts) ----
        theta0 = np.zeros(model.theta_size)
        theta0[3::5], theta0[4::5] = 1.0, 1.0  # placeholder sizes; set per instance in update()
        coefs, c0 = (np.asarray(v, dtype=float).ravel() for v in self.coef_fn(theta0))
        per_row: list[list[tuple[int, float]]] = [[] for _ in rows]
        for nz, (r, c) in enumerate(zip(self.rows_idx, self.cols_idx, strict=True)):
            per_row[r].append((int(c), float(coefs[nz])))
        self.conss = []
        for r, terms in enumerate(per_row):
            lhs, rhs = self._sides(r, c0[r])
            expr = pyscipopt.quicksum(v * self.xs[c] for c, v in terms)
            self.conss.append(m.addCons(ExprCons(expr, lhs=lhs, rhs=rhs), name=rows[r].label))
        self.coefs, self.c0 = coefs, c0
        self.m = m
        self.build_time = time.perf_counter() - start

    def _sides(self, r: int, c0: float) -> tuple[float | None, float | None]:
        lhs = None if not np.isfinite(self.lb[r]) else float(self.lb[r] - c0)
        rhs = None if not np.isfinite(self.ub[r]) else float(self.ub[r] - c0)
        return lhs, rhs

    def set_instance(self, theta: np.ndarray) -> None:
        """Change the Θ-dependent coefficients and sides (book sizes) in place."""
        self.m.freeTransform()
        coefs, c0 = (np.asarray(v, dtype=float).ravel() for v in self.coef_fn(theta))
        for nz in np.flatnonzero(coefs != self.coefs):
            self.m.chgCoefLinear(self.conss[self.rows_idx[nz]], self.xs[self.cols_idx[nz]], float(coefs[nz]))
        for r in np.flatnonzero(c0 != self.c0):
            lhs, rhs = self._sides(int(r), c0[r])
            if lhs is not None:
                self.m.chgLhs(self.conss[r], lhs)
            if rhs is not None:
                self.m.chgRhs(self.conss[r], rhs)
        self.coefs, self.c0 = coefs, c0
        q, lin = (np.asarray(v, dtype=float).ravel() for v in self.f_coef(theta))
        self.fq, self.fl = q, lin

    def solve(
        self, target: np.ndarray, weights: np.ndarray, time_limit: float
    ) -> tuple[np.ndarray | None, str, float]:
        """argmin f + Σ g (x − target)² over the block within ``time_limit`` s (and the settings' cap);
        (x or None, status, SCIP solving time)."""
        import pyscipopt

        self.m.freeTransform()
        self.m.setParam("limits/time", max(1e-3, min(self.time_cap, float(time_limit))))
        q = self.fq + weights
        lin = self.fl - 2 * weights * target
        # objective Σ q x² + lin x: q on the epigraph t of a continuous entry; z² = z for a binary
        obj = pyscipopt.quicksum(float(q[i]) * self.ts[i] + float(lin[i]) * self.xs[i] for i in self.cont)
        obj += pyscipopt.quicksum(float(q[i] + lin[i]) * self.xs[i] for i in self.bins)
        try:
            self.m.setObjective(obj, "minimize")
            self.m.optimize()
        except Exception as e:  # pyscipopt raises bare Exception on SCIP errors: report it as data
            return None, f"SCIP error: {e}", 0.0
        status = str(self.m.getStatus())
        t = float(self.m.getSolvingTime())
        if self.m.getNSols() == 0:
            return None, status, t
        sol = self.m.getBestSol()
        x = np.empty(len(self.xs))
        x[self.free] = np.clip(-lin[self.free] / (2 * q[self.free]), self.lbx[self.free], self.ubx[self.free])
        for i in self.used:
            x[i] = self.m.getSolVal(sol, self.xs[i])
        return x, status, t


class _NLPBlock:
    """The IPOPT model of the nonlinear block, built once with p = (Θ, target, weights)."""

    def __init__(self, model: BookshelfModel, settings: ADMMSettings) -> None:
        start = time.perf_counter()
        self.model, n = model, model.layout.n_vars
        x = ca.SX.sym("x", n)
        theta = ca.SX.sym("theta", model.theta_size)
        target, weights = ca.SX.sym("target", n), ca.SX.sym("weights", n)
        rows = nlp_rows(model, x, theta, settings.nlp_mode_sums)
        # ---- objective: f (§4) plus the consensus term ||x − target||²_G ----
        f = model.objective(x, theta) + ca.sum1(weights * (x - target) ** 2)
        opts: dict[str, Any] = {
            "print_time": False, "record_time": True, "error_on_fail": False,
            "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.linear_solver": "mumps",
            "ipopt.max_iter": settings.nlp_max_iter,
            "ipopt.max_wall_time": float(min(settings.nlp_time_limit, settings.time_limit)),
        }  # fmt: skip
        opts.update(dict(settings.ipopt_options))
        nlp = {
            "x": x,
            "p": ca.vertcat(theta, target, weights),
            "f": f,
            "g": ca.vertcat(*[r.expr for r in rows]),
        }
        try:
            self.solver = ca.nlpsol(f"admm_nlp_n{model.n_books}", "ipopt", nlp, opts)
        except RuntimeError as e:
            raise ValueError(
                f"casadi rejected ADMMSettings.ipopt_options {dict(settings.ipopt_options)}: {e}"
            ) from e
        self.lbg = np.array([r.lb for r in rows])
        self.ubg = np.array([r.ub for r in rows])
        self.lbx, self.ubx = model.bounds()
        self.build_time = time.perf_counter() - start

    def solve(
        self,
        theta: np.ndarray,
        target: np.ndarray,
        weights: np.ndarray,
        x0: np.ndarray,
        z: np.ndarray | None = None,
    ) -> tuple[np.ndarray | None, bool, str, float]:
        """(x or None, success, status, IPOPT wall time); ``z`` given: the mode binaries fixed to it."""
        lbx, ubx = self.lbx, self.ubx
        if z is not None:
            zs = self.model.layout.z_slice
            lbx, ubx = lbx.copy(), ubx.copy()
            lbx[zs], ubx[zs] = z, z
            x0 = x0.copy()
            x0[zs] = z
        try:
            out = self.solver(x0=x0, p=np.concatenate([theta, target, weights]), lbx=lbx, ubx=ubx,
                              lbg=self.lbg, ubg=self.ubg)  # fmt: skip
        except RuntimeError as e:  # the backend gave up without a result
            return None, False, f"backend error: {e}", 0.0
        stats = self.solver.stats()
        # IPOPT relaxes bounds by ~1e-8 (bound_relax_factor): clip, so a lying book's r00 is not −1e-8
        x = np.clip(np.asarray(out["x"], dtype=float).ravel(), lbx, ubx)
        if not np.all(np.isfinite(x)):
            return (
                None,
                False,
                str(stats.get("return_status", "unknown")),
                float(stats.get("t_wall_total", 0.0)),
            )
        return (
            x,
            bool(stats.get("success", False)),
            str(stats.get("return_status", "unknown")),
            float(stats.get("t_wall_total", 0.0)),
        )


@dataclass
class _Built:
    model: BookshelfModel
    miqp: _MIQPBlock
    nlp: _NLPBlock
    scales: np.ndarray


class ADMMSolver:
    """ADMM of §7 between the MIQP (SCIP) and NLP (IPOPT) blocks.

    ``solve(instance, guess) -> SolveResult``; ``SolverPolicy(ADMMSolver(), guess="manual")`` works.
    """

    def __init__(self, settings: ADMMSettings | None = None, model_config: ModelConfig | None = None) -> None:
        self.settings = settings or ADMMSettings()
        self.model_config = model_config or ModelConfig()
        self._built: dict[tuple[int, float, float], _Built] = {}

    def _build(self, instance: Instance) -> _Built:
        key = shelf_key(instance)
        if key not in self._built:
            model = BookshelfModel.for_instance(instance, self.model_config)
            miqp, nlp = _MIQPBlock(model, self.settings), _NLPBlock(model, self.settings)
            self._built[key] = _Built(model, miqp, nlp, consensus_scales(model, self.settings))
        return self._built[key]

    def model_for(self, instance: Instance) -> BookshelfModel:
        """The MIBLP this solver uses for the instance's N and shelf."""
        return self._build(instance).model

    @property
    def finishes(self) -> bool:
        """Whether an unconverged run ends with the fixed-mode NLP solve (``ADMMSettings.finish``)."""
        if self.settings.finish is None:
            return self.model_config.lean_support == "contact"
        return self.settings.finish

    def solve(self, instance: Instance, guess: Guess = "manual", trial: int = 1) -> SolveResult:
        """Run ADMM from ``guess`` (seeds the NLP block); hitting the cap gives found=False.

        ``trial`` is ignored (kept for the Solver protocol): the result's ``trials`` counts ADMM
        iterations, as the paper does.

        Raises:
            ValueError: misuse only: an unknown guess, bad shapes, NaN, a manual guess without a
                before-scene.
        """
        del trial  # trials = iterations (§8)
        built = self._build(instance)
        start = time.perf_counter()
        s, model = self.settings, built.model
        theta = instance.theta
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"instance Θ contains NaN or inf: {theta}")
        x2 = np.clip(initial_guess_vector(model, instance, guess), built.nlp.lbx, built.nlp.ubx)
        w = np.zeros_like(x2)
        rho = s.rho
        weights = rho * built.scales**2
        t0 = time.perf_counter()
        built.miqp.set_instance(theta)
        miqp_time = time.perf_counter() - t0
        nlp_time, solver_time = 0.0, 0.0
        x1: np.ndarray | None = None
        residuals: list[float] = []
        status, found, nlp_ok, it = "iteration cap", False, False, 0
        nlp_statuses: list[str] = []
        deadline = start + s.time_limit
        for it in range(1, s.max_iter + 1):  # noqa: B007 (it is reported after the loop)
            # ---- mixed-integer block: modes and linear geometry near x2 − w ----
            t0 = time.perf_counter()
            if t0 >= deadline:
                status, it = "time limit", it - 1
                break
            x1_new, miqp_status, t_scip = built.miqp.solve(x2 - w, weights, deadline - t0)
            miqp_time += time.perf_counter() - t0
            solver_time += t_scip
            if x1_new is None:
                status = f"MIQP block failed: {miqp_status}"
                break
            x1 = x1_new
            # ---- nonlinear block: exact rotations and separation near x1 + w ----
            t0 = time.perf_counter()
            if t0 >= deadline:
                status = "time limit"
                break
            x2_new, nlp_ok, nlp_status, t_ipopt = built.nlp.solve(theta, x1 + w, weights, x2)
            nlp_time += time.perf_counter() - t0
            solver_time += t_ipopt
            nlp_statuses.append(nlp_status)
            if x2_new is None:
                status = f"NLP block failed: {nlp_status}"
                break
            x2 = x2_new
            # ---- scaled dual update, weight growth ----
            residual = float(np.max(built.scales * np.abs(x1 - x2)))
            residuals.append(residual)
            w = w + x1 - x2
            if nlp_ok and residual <= s.tol:
                exact = model.max_violation(x2, theta)
                exact_worst = worst_violation(exact)
                if s.exact_tol is None or exact_worst <= s.exact_tol:
                    status, found = "converged", True
                    break
            if s.stall_iter is not None and len(residuals) > s.stall_iter:
                if residuals[-1] > 0.99 * residuals[-1 - s.stall_iter]:
                    status = "stalled"
                    break
            growth = min(s.gamma, s.rho_max / rho)
            rho *= growth
            weights = weights * growth
            w = w / growth
        finished = None
        if self.finishes and not found and x1 is not None and time.perf_counter() < deadline:
            t0 = time.perf_counter()
            finished = self._finish(built, theta, x2)
            nlp_time += time.perf_counter() - t0
            solver_time += finished[2]
            nlp_statuses.append(finished[1])
            if finished[0] is not None:
                status, found, x2 = "finished", True, finished[0]
        wall = time.perf_counter() - start
        placement = model.placement(x2)
        violations = model.max_violation(x2, theta)
        worst = worst_violation(violations)
        busy = miqp_time + nlp_time
        return SolveResult(
            found=found,
            placement=placement if found else None,
            objective=float(model.objective(x2, theta)) if found else None,
            status=status,
            trials=max(it, 1),
            wall_time=wall,
            solver_time=solver_time,
            binaries=model.binaries(x2),
            x=x2,
            max_violation=worst,
            violations=violations,
            iterations=it,
            extras={
                "build_time": built.miqp.build_time + built.nlp.build_time,
                "miqp_time": miqp_time,
                "nlp_time": nlp_time,
                "miqp_share": miqp_time / busy if busy > 0 else float("nan"),
                "nlp_share": nlp_time / busy if busy > 0 else float("nan"),
                "residuals": residuals,
                "residual": residuals[-1] if residuals else float("nan"),
                "consensus_gap": float(np.max(np.abs(x1 - x2))) if x1 is not None else float("nan"),
                "nlp_statuses": nlp_statuses,
                "x1": x1,
                "miqp_binaries": None if x1 is None else np.rint(x1[model.layout.z_slice]).astype(np.int8),
                "last_placement": placement,
                "finish_status": None if finished is None else finished[1],
            },
        )

    def _finish(
        self, built: _Built, theta: np.ndarray, x2: np.ndarray
    ) -> tuple[np.ndarray | None, str, float]:
        """The NLP block without the consensus term and with z fixed to x2's modes: (x if it holds the
        exact rows within ``exact_tol``, else None; IPOPT's status; IPOPT's time)."""
        model = built.model
        _, z = model.layout.strongest_modes(x2)
        zero = np.zeros_like(x2)
        x, ok, status, t = built.nlp.solve(theta, zero, zero, x2, z=z)
        if x is None or not ok:
            return None, status, t
        tol = self.settings.exact_tol
        if tol is not None and worst_violation(model.max_violation(x, theta)) > tol:
            return None, f"{status}, exact rows violated", t
        return x, status, t
