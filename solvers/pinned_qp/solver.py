"""The pinned QP (Algorithm 2, formulation.md §5.5): a binary vector fixes modes and cells; solve the rest.

Given the 130-vector y of :mod:`solvers.miqp` (z | θ bits | a bits | v bits), decode every group
into its section and solve the convex QP

    min f(x; Θ)   (§4, separable convex: x², y², r00² of the stored books)
    s.t. the rows A, C, E–L of :mod:`solvers.model` with z fixed (rows of modes that are off are
         dropped: their bounds become ±∞), every square ξ² replaced by the selected section's chord
         σ = (l + u)ξ − lu with l ≤ ξ ≤ u, every product a·v by Σ_c λ_c a_c v_c over the selected
         cell's four corners c (a = Σλ a_c, v = Σλ v_c, Σλ = 1, λ ≥ 0); B and D as bounds.

Variables: the model's 74 continuous entries (N = 3) and 20 σ, plus per product either one ω and
the selected cell's 4 McCormick inequalities (``product_form="envelope"``, default: the convex hull
of a·v on a box is exactly the 4-corner set, so the QP is the same; its KKT system is smaller and
PIQP is about 30 % faster) or the 4 corner weights λ of §5.5 (``"corners"``, the paper's form). The
sparsity pattern is the same for every Θ and y, so one backend object per (N, shelf, backend) is
kept alive and only values are updated (qpsolvers rebuilds per call). Backends: ``"piqp"``
(default: fastest here and right on every infeasible candidate, benchmarks/miqp_results.md),
``"osqp"`` (the paper's; warm-started from the previous candidate; misses some feasible
candidates at its iteration limit), and through qpsolvers (rebuilt per call, for cross-checks)
``"qpsolvers:<name>"`` such as ``"qpsolvers:clarabel"``, ``"qpsolvers:daqp"``. Whatever the
backend says, ``found`` also requires the returned point to satisfy the QP's rows and bounds within
``feas_tol`` (checked here); the placement is judged by ``bookshelf_env.verify.verify`` by callers.
Inactive mode rows (z = 0) are dropped: bounds ±∞ (PIQP: zero row, 0 ≤ 1, same pattern).

Backend options (forwarded verbatim): OSQP ``eps_abs``, ``eps_rel``, ``max_iter``, ``polishing``;
PIQP ``eps_abs``, ``eps_rel``, ``max_iter``; qpsolvers keyword arguments of the named solver.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bookshelf_env.instance import Instance
from solvers.model import BookshelfModel, ModelConfig, gates_hold, shelf_key, worst_violation
from solvers.pinned_qp.structure import QPData, QPStructure
from solvers.relaxation import BinaryLayout, GridConfig
from solvers.result import SolveResult

PERSISTENT_BACKENDS = ("piqp", "osqp")
PIN_GROUPS = ("modes", "theta", "a", "v")  # the bit groups of the 130-vector (§5.4)


@dataclass(frozen=True)
class PinnedQPSettings:
    """Settings of :class:`PinnedQP`."""

    backend: str = "piqp"  # "piqp", "osqp" or "qpsolvers:<solver name>"
    feas_tol: float = 1e-4  # max row / bound residual of the returned point to call it found
    warm_start: bool = True  # OSQP: start each candidate from the previous solution (paper)
    exact_violations: bool = False  # also evaluate the exact rows A–L (adds about 1 ms)
    # "corners": 4 corner weights λ per product (§5.5, the paper's); "envelope": one ω per product
    # and the cell's 4 McCormick inequalities, the same feasible set with a smaller KKT system
    product_form: str = "envelope"
    backend_options: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim
    # which bit groups of the candidate are pinned: all of them (the paper's 130 bits) or all but the
    # vertex cells ("v"), the bits a nearest neighbour gets wrong most often (verified-route.md); an
    # unpinned v ranges over the hull of its cells, its McCormick envelope over the whole range (a
    # true relaxation). The modes, θ and a must stay pinned: a square (r00², r10², a²) is replaced by
    # its section's chord as an equality, which over the hull of all sections contradicts the
    # unit-circle rows (for r10 on [−1, 1] the chord is σ = 1), so every candidate would be infeasible
    pinned: tuple[str, ...] = PIN_GROUPS

    def __post_init__(self) -> None:
        if (
            not isinstance(self.pinned, tuple)
            or set(self.pinned) - set(PIN_GROUPS)
            or not ({"modes", "theta", "a"} <= set(self.pinned))
        ):
            raise ValueError(
                f"PinnedQPSettings.pinned must be {PIN_GROUPS} or ('modes', 'theta', 'a') (only the vertex "
                f"cells may be unpinned: the chords of θ and a are no relaxation), got {self.pinned!r}"
            )
        if not isinstance(self.backend, str) or not (
            self.backend in PERSISTENT_BACKENDS or self.backend.startswith("qpsolvers:")
        ):
            raise ValueError(
                f"PinnedQPSettings.backend must be one of {PERSISTENT_BACKENDS} or 'qpsolvers:<name>', "
                f"got {self.backend!r}"
            )
        if self.product_form not in ("corners", "envelope"):
            raise ValueError(
                f"PinnedQPSettings.product_form must be 'corners' or 'envelope', got {self.product_form!r}"
            )
        if not np.isfinite(self.feas_tol) or self.feas_tol <= 0:
            raise ValueError(f"PinnedQPSettings.feas_tol must be positive, got {self.feas_tol!r}")
        if not isinstance(self.backend_options, Mapping):
            raise ValueError(
                f"PinnedQPSettings.backend_options must be a mapping, got {self.backend_options!r}"
            )


class PinnedQP:
    """Algorithm 2's pinned QP; ``solve(instance, binaries) -> SolveResult`` (found = QP-feasible).

    One backend object per (N, shelf) is kept and updated in place. A candidate whose mode bits
    are not one-hot per book is rejected without a solve (status ``"invalid_modes"``), and so is one
    that breaks a rule on the modes alone (the physical model's K5 / L5: ``"infeasible_modes"``).
    """

    def __init__(
        self,
        settings: PinnedQPSettings | None = None,
        model_config: ModelConfig | None = None,
        grid: GridConfig | None = None,
    ) -> None:
        self.settings = settings or PinnedQPSettings()
        self.model_config = model_config or ModelConfig()
        self.grid = grid or GridConfig()
        self._structures: dict[tuple, QPStructure] = {}
        self._backends: dict[tuple, Any] = {}
        self._theta_cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}

    # ---- structure and per-instance data ----
    def structure(self, instance: Instance) -> QPStructure:
        key = shelf_key(instance)
        if key not in self._structures:
            self._structures[key] = QPStructure(
                BookshelfModel.for_instance(instance, self.model_config),
                self.grid,
                self.settings.product_form,
            )
        return self._structures[key]

    def binary_layout(self, instance: Instance) -> BinaryLayout:
        return self.structure(instance).bl

    def _theta_part(self, st: QPStructure, theta: np.ndarray):
        tk = (id(st), theta.tobytes())
        if tk not in self._theta_cache:
            if len(self._theta_cache) > 64:
                self._theta_cache.clear()
            mono = st.theta_monomials(st.model.extended_theta(theta))
            lin_vals = st.lin_map @ mono  # per COO entry: θ-dependent coefficients
            consts = st.const_map @ mono  # per model row
            self._theta_cache[tk] = (lin_vals, consts, st.linear_cost(theta), mono)
        return self._theta_cache[tk]

    def data(self, instance: Instance, binaries: np.ndarray) -> QPData | str:
        """QP data for a candidate, or a status string if the candidate is invalid on its face."""
        st = self.structure(instance)
        y = np.asarray(binaries)
        if y.shape != (st.bl.n_bits,):
            raise ValueError(
                f"binaries must have shape ({st.bl.n_bits},) for N = {instance.n_books}, got {y.shape}"
            )
        if not np.all((y == 0) | (y == 1)):
            raise ValueError("binaries must be 0/1")
        z = y[: st.bl.n_z].astype(float)
        if np.any(np.add.reduceat(z[st.mode_order], st.mode_starts) != 1):
            return "invalid_modes"  # not exactly one mode per book
        lin_vals, consts, q, _ = self._theta_part(st, instance.theta)
        qsec = st.bl.sections(y)
        boxes = st.box_table[np.arange(len(st.box_vars)), qsec[st.box_group]]  # (n_box, 2)
        free = st.free_mask(self.settings.pinned)
        if free.any():
            boxes[free] = st.box_hull[free]
        vals = np.zeros(len(st.perm))
        vals += lin_vals
        vals[st.const_entries] = st.const_values
        # corners c = 0..3: (a_lo, v_lo), (a_lo, v_hi), (a_hi, v_lo), (a_hi, v_hi)
        ab, vb = boxes[st.pa_box], boxes[st.pv_box]
        ca = np.stack([ab[:, 0], ab[:, 0], ab[:, 1], ab[:, 1]], axis=1)
        cv = np.stack([vb[:, 0], vb[:, 1], vb[:, 0], vb[:, 1]], axis=1)
        if st.form == "corners":
            vals[st.lam_e] = st.lam_s * ca[st.lam_k, st.lam_c] * cv[st.lam_k, st.lam_c]
            vals[st.hull_a[:, 0]] = -ca[st.hull_a[:, 1], st.hull_a[:, 2]]
            vals[st.hull_v[:, 0]] = -cv[st.hull_v[:, 1], st.hull_v[:, 2]]
        else:
            al, ah, vl, vh = ab[:, 0], ab[:, 1], vb[:, 0], vb[:, 1]
            # ω ≥ al v + vl a − al vl, ω ≥ ah v + vh a − ah vh,
            # ω ≤ ah v + vl a − ah vl, ω ≤ al v + vh a − al vh
            vals[st.env[:, :, 0]] = -np.stack([vl, vh, vl, vh], axis=1)
            vals[st.env[:, :, 1]] = -np.stack([al, ah, ah, al], axis=1)
        sb = boxes[st.sq_box]
        vals[st.chord_e] = -(sb[:, 0] + sb[:, 1])
        # bounds of the model rows: constant and the mode binary moved to the right-hand side
        lo, hi = np.empty(st.m), np.empty(st.m)
        nmr = st.n_model_rows
        zon = gates_hold(st.gate_z, st.gate_req, z)
        shift = consts + st.row_zcoef  # value of the z part where the gate holds
        lo[:nmr] = np.where(zon, st.row_lb - shift, -np.inf)
        hi[:nmr] = np.where(zon, st.row_ub - shift, np.inf)
        mode_only = st.mode_only_rows
        if np.any((lo[mode_only] > 1e-9) | (hi[mode_only] < -1e-9)):
            return "infeasible_modes"  # a rule on the modes alone fails: no QP to solve
        lo[nmr : st.r_hull] = hi[nmr : st.r_hull] = -(sb[:, 0] * sb[:, 1])
        if st.form == "corners":
            lo[st.r_hull :] = hi[st.r_hull :] = np.tile([0.0, 0.0, 1.0], len(st.products))
        else:
            al, ah, vl, vh = ab[:, 0], ab[:, 1], vb[:, 0], vb[:, 1]
            rhs = np.stack([-al * vl, -ah * vh, -ah * vl, -al * vh], axis=1)
            inf = np.full_like(al, np.inf)
            lo[st.r_hull :] = np.stack([rhs[:, 0], rhs[:, 1], -inf, -inf], axis=1).ravel()
            hi[st.r_hull :] = np.stack([inf, inf, rhs[:, 2], rhs[:, 3]], axis=1).ravel()
        x_lb, x_ub = st.x_lb.copy(), st.x_ub.copy()
        x_lb[st.box_vars] = np.maximum(x_lb[st.box_vars], boxes[:, 0])
        x_ub[st.box_vars] = np.minimum(x_ub[st.box_vars], boxes[:, 1])
        if np.any(x_lb > x_ub):
            return "empty_section"
        return QPData(vals[st.perm], lo, hi, x_lb, x_ub, q, z, boxes)

    # ---- backends (one module each) ----
    def _backend(self, key: tuple) -> Any:
        """The kept backend object of one (N, shelf, backend)."""
        if key not in self._backends:
            name, opts = self.settings.backend, self.settings.backend_options
            if name == "piqp":
                from solvers.pinned_qp.piqp_backend import PIQPBackend

                self._backends[key] = PIQPBackend(opts)
            elif name == "osqp":
                from solvers.pinned_qp.osqp_backend import OSQPBackend

                self._backends[key] = OSQPBackend(opts, warm_start=self.settings.warm_start)
            else:
                from solvers.pinned_qp.qpsolvers_backend import QPSolversBackend

                self._backends[key] = QPSolversBackend(name.split(":", 1)[1], opts)
        return self._backends[key]

    def relaxation_point(self, st: QPStructure, d: QPData, u: np.ndarray) -> tuple:
        """(square variables, their σ, product pairs, their ω) at the QP point u, for a MIQP start."""
        sigma = u[st.nx : st.nx + len(st.squares)]
        omega = []
        for k in range(len(st.products)):
            (al, ah), (vl, vh) = d.boxes[st.pa_box[k]], d.boxes[st.pv_box[k]]
            omega.append(st.product_value(u, k, (al, ah, vl, vh)))
        return st.squares, np.array(sigma), st.products, np.array(omega)

    # ---- public ----
    def solve(self, instance: Instance, guess: np.ndarray, trial: int = 1) -> SolveResult:
        """Solve the pinned QP of ``instance`` for the binary vector ``guess``; never raises on infeasible."""
        start = time.perf_counter()
        st = self.structure(instance)
        d = self.data(instance, guess)
        if isinstance(d, str):
            return SolveResult(
                False,
                None,
                None,
                d,
                trials=trial,
                wall_time=time.perf_counter() - start,
                binaries=np.asarray(guess, dtype=np.int8),
            )
        key = (*shelf_key(instance), self.settings.backend)
        status, u, solver_time, iters = self._backend(key).solve(st, d)
        residual = self.residual(st, d, u) if u is not None and np.all(np.isfinite(u)) else np.inf
        found = residual <= self.settings.feas_tol and status in ("solved", "optimal", "solved inaccurate")
        lay = st.model.layout
        x = None
        placement = objective = None
        violations: dict[str, float] = {}
        worst = None
        if u is not None and np.all(np.isfinite(u)):
            x = np.zeros(lay.n_vars)
            x[: st.nx] = u[: st.nx]
            x[lay.z_slice] = d.z
            placement = st.model.placement(x)
            objective = float(st.model.objective(x, instance.theta))
            if self.settings.exact_violations:
                violations = st.model.max_violation(x, instance.theta)
                worst = worst_violation(violations)
        extras: dict[str, Any] = {"qp_residual": float(residual), "last_placement": placement, "u": u}
        if u is not None and np.all(np.isfinite(u)):
            # only a MIQP start reads it (solvers.miqp): computed when asked, not on every candidate
            extras["relaxation"] = functools.partial(self.relaxation_point, st, d, u)
        return SolveResult(
            found=bool(found),
            placement=placement if found else None,
            objective=objective if found else None,
            status=status,
            trials=trial,
            wall_time=time.perf_counter() - start,
            solver_time=solver_time,
            binaries=np.asarray(guess, dtype=np.int8),
            x=x,
            max_violation=worst,
            violations=violations,
            iterations=iters,
            extras=extras,
        )

    @staticmethod
    def residual(st: QPStructure, d: QPData, u: np.ndarray) -> float:
        """Largest violation of the QP's rows and bounds at u."""
        r = st.full(d.A_data) @ u
        with np.errstate(invalid="ignore"):
            viol = np.concatenate([d.lo - r, r - d.hi, d.x_lb - u, u - d.x_ub])
        return float(np.nanmax(np.maximum(viol, 0.0), initial=0.0))
