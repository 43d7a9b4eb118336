"""Exact re-solve: fix a candidate's modes, rotations and separating normals; solve the convex QP left.

Given an instance and any candidate model vector x (the pinned QP's point, the full MIQP's, an
MPCC solution, or a KNN neighbour's stored solution of another instance), following
shared/design/verified-route.md ("The exact re-solve"):

- modes: the largest z of each book (x's rounding when z is near one-hot);
- rotations: θ_b = atan2(r10, r00) (or θ_b ± π, the same rectangle) clipped into its mode's range
  (rows H–L: upright |sin θ| ≤ ε_θ, lying |sin θ| ≥ 1 − ε_θ on its side, lean-left θ ≥ 0,
  lean-right θ ≤ 0, and |θ| ≥ atan(W/H) for a lean on a neighbour, which K2 / L2 need);
  r00, r01, r10, r11 become the constants of R(θ_b);
- normals: a_j of a lean contact pair (K1 / L1) is a face normal R(θ) e_x (``lean_normals``);
  every other a_j comes from ``normals``: "mix" the separating axis of THIS instance's rectangles at
  x's poses (measured best from KNN neighbours), "vertices" that of x's own vertex entries,
  "guess" x's a_j normalised.

The QP. Variables: per book p = (x, y) and v1..v4; per pair b_j (46 for N = 3). Objective:
f(x; Θ) of :mod:`solvers.model` (separable convex: x², y² of the stored books; r00 is fixed).
Constraints: the rows A, C, E, F, H–L of :mod:`solvers.model` with R, a and z constant, which makes
every bilinear row linear and exact (v = p + R h, a_jᵀv ≤ b_j, the lean contacts); no grid cells.
B and D are bounds (the shelf box widened by ``bound_slack`` = 1e-5 px); rows of modes that are
off are dropped; rows no variable enters (C, F, the sin θ mode rows) hold by construction and are
checked. A found x is therefore a point of the MIBLP with these modes (the box within
``bound_slack``); ``max_violation`` is computed from the QP's own residual, which is the exact
rows at x, against the unwidened bounds (``exact_violations`` adds model.max_violation per family).

Backend: PIQP (``piqp.SparseSolver``), one object per (N, shelf) kept alive with a fixed sparsity
pattern (explicit zeros kept; inactive mode rows become 0 ≤ 1), only values updated per call; the
row coefficients are a casadi function of (R, a, z, Θ) built once per (N, shelf). Warm start:
none (PIQP is an interior-point method; the candidate fixes R, a and z only). ``found`` needs
PIQP's "solved" and this module's own residual check of every QP row, bound and fixed row within
``feas_tol``; whether the placement works is ``bookshelf_env.verify``'s verdict, not this one's.

Backend options (``backend_options``, PIQP setting names, forwarded verbatim): ``eps_abs``,
``eps_rel``, ``eps_duality_gap_rel``, ``check_duality_gap``; the iteration cap and the KKT solver
are the settings ``max_iter`` and ``kkt_solver``. PIQP's relative duality gap is measured against
|f| ≈ K(Θ) ~ 1e4 px², so with its defaults positions are accurate to ~1e-3 px (irrelevant to
``verify``'s 1 px tolerances); ``eps_duality_gap_rel=1e-12`` gives ~3e-5 px for ~4 more iterations.

Example::

    resolver = ExactResolver()
    result = resolver.solve(instance, neighbour_x)   # SolveResult; found, placement, x, ...
    result.extras["theta"], result.extras["normals"]  # what the candidate fixed
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import casadi as ca
import numpy as np
import scipy.sparse as sp

from bookshelf_env.geometry import vertices
from bookshelf_env.instance import Instance
from solvers.model import FAMILIES, BookshelfModel, ModelConfig, gate_table, gates_hold, shelf_key
from solvers.persistent_qp import PersistentPIQP
from solvers.result import SolveResult

NORMAL_SOURCES = ("mix", "vertices", "guess")
LEAN_NORMALS = ("contact", "face", "none")
ROTATION_FIELDS = ("r00", "r01", "r10", "r11")
_ANGLE_MARGIN = 1e-7  # rad inside a mode's angle bound, so its row holds after rounding (≤ 1e-5 px)
_MIN_NORM = 1e-9  # a guessed a_j or a polygon edge shorter than this is degenerate
_CONTACT_TOL = 1e-6  # px: corners this close to the leaning book's face line keep that face


@dataclass(frozen=True)
class ExactResolveSettings:
    """Settings of :class:`ExactResolver`."""

    # a_j of a pair that is not a lean contact: "mix" the separating axis of this instance's
    # rectangles at x's poses (θ as fixed), "vertices" that of x's own vertex entries (a neighbour's
    # book sizes), "guess" x's a_j normalised (falls back to "mix" where a_j ≈ 0)
    normals: str = "mix"
    # a_j of a lean contact pair (K1 / L1 against a neighbour): "contact" the face the contact lies
    # on at x (the leaning book's, or the neighbour's when x's corner rests on that face instead),
    # "face" always the leaning book's face normal (verified-route.md), "none" as ``normals``
    lean_normals: str = "contact"
    # PIQP iteration cap; None: PIQP's own (250). With the KKT solver below found solves took ≤ 22
    # iterations and a cap of 30 changed no count (benchmarks/run.py exact --max-iter none 30)
    max_iter: int | None = None
    # PIQP's KKT solver (a piqp.KKTSolver name). Measured on 127 feasible re-solves (Clarabel as the
    # judge), PIQP's default "sparse_ldlt" stalled at its iteration limit on 14 of them, the condensed
    # "sparse_ldlt_cond" solved all in ≤ 15 iterations and faster (benchmarks/run.py exact --kkt)
    kkt_solver: str = "sparse_ldlt_cond"
    feas_tol: float = 1e-4  # px, largest residual of the QP's rows and bounds to call it found
    # px: the shelf box (B) and the position bounds are widened by this. An IPOPT solution (the MPCC)
    # relaxes bounds by 1e-8 relative, 8.8e-7 px at the walls: a shelf packed wall to wall is then
    # infeasible once θ is fixed. max_violation still measures against the unwidened bounds
    bound_slack: float = 1e-5
    exact_violations: bool = False  # also run model.max_violation (per family; ≈ 0.6 ms)
    backend_options: Mapping[str, Any] = field(default_factory=dict)  # PIQP settings, verbatim

    def __post_init__(self) -> None:
        for name, allowed in (("normals", NORMAL_SOURCES), ("lean_normals", LEAN_NORMALS)):
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"ExactResolveSettings.{name} must be one of {allowed}, got {getattr(self, name)!r}"
                )
        if self.max_iter is not None and (
            isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1
        ):
            raise ValueError(
                f"ExactResolveSettings.max_iter must be None or an int >= 1, got {self.max_iter!r}"
            )
        if (
            isinstance(self.feas_tol, bool)
            or not isinstance(self.feas_tol, int | float)
            or not np.isfinite(self.feas_tol)
            or self.feas_tol <= 0
        ):
            raise ValueError(
                f"ExactResolveSettings.feas_tol must be a positive finite number (px), got {self.feas_tol!r}"
            )
        if (
            isinstance(self.bound_slack, bool)
            or not isinstance(self.bound_slack, int | float)
            or not 0 <= self.bound_slack <= 1e-2
        ):
            raise ValueError(
                f"ExactResolveSettings.bound_slack must be in [0, 0.01] px, got {self.bound_slack!r}"
            )
        if not isinstance(self.exact_violations, bool):
            raise ValueError(
                f"ExactResolveSettings.exact_violations must be a bool, got {self.exact_violations!r}"
            )
        if not isinstance(self.backend_options, Mapping):
            raise ValueError(
                f"ExactResolveSettings.backend_options must be a mapping, got {self.backend_options!r}"
            )
        import piqp

        kkt = [k for k in piqp.KKTSolver.__members__ if k.startswith("sparse_")]  # SparseSolver's
        if self.kkt_solver not in kkt:
            raise ValueError(f"ExactResolveSettings.kkt_solver must be one of {kkt}, got {self.kkt_solver!r}")
        known = {k for k in dir(piqp.SparseSolver().settings) if not k.startswith("_")}
        unknown = sorted(set(self.backend_options) - known)
        if unknown:
            raise ValueError(
                f"ExactResolveSettings.backend_options has unknown PIQP settings {unknown}; "
                f"known: {sorted(known)}"
            )
        for name in ("max_iter", "kkt_solver"):
            if name in self.backend_options:
                raise ValueError(
                    f"ExactResolveSettings.backend_options must not set {name!r}; "
                    f"use ExactResolveSettings.{name}"
                )


class _Structure:
    """The re-solve QP of one (N, shelf): pattern, coefficient function and index arrays. Built once."""

    def __init__(self, model: BookshelfModel) -> None:
        self.model, lay = model, model.layout
        nb = lay.n_bodies
        # ---- index arrays into x ----
        self.rot = np.array([[lay.book(b, f) for f in ROTATION_FIELDS] for b in range(nb)])
        self.pos = np.array([[lay.book(b, "x"), lay.book(b, "y")] for b in range(nb)])
        self.vert = np.array([[[lay.book(b, f"v{k}x"), lay.book(b, f"v{k}y")] for k in range(1, 5)]
                              for b in range(nb)])  # fmt: skip
        self.normal = np.array([[lay.pair(j, "a0"), lay.pair(j, "a1")] for j in range(lay.n_pairs)])
        self.pairs = np.array(lay.pairs)
        # ---- split of x: R, a, z are constants of the QP (w); p, v, b its variables (u) ----
        fixed = np.concatenate([self.rot.ravel(), self.normal.ravel(), np.arange(lay.z_start, lay.n_vars)])
        self.fixed = fixed
        self.free = np.setdiff1d(np.arange(lay.n_vars), fixed)
        n_u, n_w = len(self.free), len(fixed)
        u, w, th = ca.SX.sym("u", n_u), ca.SX.sym("w", n_w), ca.SX.sym("theta", model.theta_size)
        x: list[Any] = [None] * lay.n_vars
        for k, i in enumerate(self.free):
            x[i] = u[k]
        for k, i in enumerate(fixed):
            x[i] = w[k]
        # ---- rows A, C, E, F, H–L (B, D are bounds; G holds for one-hot z) ----
        rows = model.rows(x, th, [f for f in FAMILIES if f not in ("B", "D", "G")])
        g = ca.vertcat(*[r.expr for r in rows])
        self.lb, self.ub = np.array([r.lb for r in rows]), np.array([r.ub for r in rows])
        self.labels = tuple(r.label for r in rows)
        jac = ca.jacobian(g, u)
        assert not ca.depends_on(jac, u), "with R, a and z fixed every row is affine in (p, v, b)"
        # the gate literals of each row (index into z, required value): enforced where all hold
        self.gate_z, self.gate_req = gate_table([r.gate for r in rows], lay.z_start)
        gated = np.any(self.gate_z >= 0, axis=1)
        for r, c in zip(*ca.jacobian(g, w[n_w - lay.n_binaries :]).sparsity().get_triplet(), strict=True):
            assert c in self.gate_z[r], f"row {rows[r].label}: a mode binary outside its gate"
        has_u = np.zeros(len(rows), dtype=bool)
        has_u[jac.sparsity().get_triplet()[0]] = True
        eq = has_u & (self.lb == self.ub)
        assert not np.any(eq & gated), "mode rows are one-sided"
        self.eq_rows, self.ineq_rows = np.nonzero(eq)[0], np.nonzero(has_u & ~eq)[0]
        self.const_rows = np.nonzero(~has_u)[0]
        # ---- coefficients: g = J(w, Θ) u + g0(w, Θ); f = ½ uᵀPu + q(Θ)ᵀu + const ----
        zero = ca.DM.zeros(n_u)
        jac_eq, jac_in = (ca.jacobian(g[[int(r) for r in idx]], u) for idx in (self.eq_rows, self.ineq_rows))
        f = model.objective(x, th)
        hess = ca.hessian(f, u)[0]
        assert not ca.depends_on(hess, ca.vertcat(w, th)), "f is a fixed convex quadratic in u"
        self.coefficients = ca.Function(
            f"exact_resolve_n{model.n_books}",
            [w, th],
            [
                jac_eq.get_nz(False, slice(None)),
                jac_in.get_nz(False, slice(None)),
                ca.densify(ca.substitute(g, u, zero)),
                ca.densify(ca.substitute(ca.gradient(f, u), u, zero)),
            ],
        )
        # evaluated in place on numpy buffers: a plain call costs ~0.2 ms in conversions, this ~5 µs
        self.w_in, self.theta_in = np.zeros(n_w), np.zeros(model.theta_size)
        self.coef_out = [np.zeros(self.coefficients.nnz_out(i)) for i in range(4)]
        self._buffer, self._evaluate = self.coefficients.buffer()
        for i, arg in enumerate((self.w_in, self.theta_in)):
            self._buffer.set_arg(i, memoryview(arg))
        for i, res in enumerate(self.coef_out):
            self._buffer.set_res(i, memoryview(res))
        self.A_eq, self.G = _csc(jac_eq.sparsity()), _csc(jac_in.sparsity())
        self.G_row = self.G.indices.copy()  # ineq-block row of each nonzero
        self._patterns: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.P_upper = sp.triu(sp.csc_matrix(ca.DM(hess).sparse()), format="csc")
        lbx, ubx = model.bounds()
        self.x_lb, self.x_ub = lbx[self.free], ubx[self.free]
        # ---- what fix() reads: each body's mode binaries, and the edges of every pair's axes ----
        self.mode_names = tuple(lay.modes(b) for b in range(nb))
        mode_index = [[lay.z(b, m) for m in lay.modes(b)] for b in range(nb)]
        width = max(len(idx) for idx in mode_index)
        # (bodies, most modes) z indices, a short row padded with its last entry and masked by mode_pad
        self.mode_matrix = np.array([np.pad(i, (0, width - len(i)), mode="edge") for i in mode_index])
        self.mode_pad = np.array([[k >= len(i) for k in range(width)] for i in mode_index])
        self.bodies = np.arange(nb)
        self.axes = axis_candidates(self.pairs)

    def pattern(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For the one-hot modes ``z``: which inequality rows and which of their Jacobian's nonzeros
        are enforced, and the enforced rows no variable enters. Kept per pattern."""
        key = z.tobytes()
        known = self._patterns.get(key)
        if known is None:
            active = gates_hold(self.gate_z, self.gate_req, z)
            on = active[self.ineq_rows]
            known = self._patterns[key] = (on, on[self.G_row], self.const_rows[active[self.const_rows]])
        return known

    def coefficient_values(self, w: np.ndarray, theta: np.ndarray, copy: bool = True) -> list[np.ndarray]:
        """``coefficients(w, Θ)`` as four arrays (the equality and inequality Jacobians' nonzeros,
        g0, q): fresh copies, or with ``copy=False`` the kept buffers the next call overwrites."""
        self.w_in[:], self.theta_in[:] = w, theta
        self._evaluate()
        return [out.copy() for out in self.coef_out] if copy else self.coef_out


def _csc(sparsity: ca.Sparsity) -> sp.csc_matrix:
    """A scipy CSC matrix with casadi's pattern (both column-major), its values to be filled in."""
    colind, row = np.array(sparsity.colind()), np.array(sparsity.row())
    return sp.csc_matrix((np.zeros(len(row)), row, colind), shape=(sparsity.size1(), sparsity.size2()))


class ExactResolver:
    """``solve(instance, guess, trial) -> SolveResult``: the exact re-solve of a candidate model vector.

    A solver leaf: it builds no other solver. One PIQP object per (N, shelf) is kept and updated in
    place. An infeasible QP, a PIQP failure or the iteration cap is ``found=False``, never an
    exception; a guess of the wrong shape or with NaN / inf raises ValueError.
    """

    def __init__(
        self, settings: ExactResolveSettings | None = None, model_config: ModelConfig | None = None
    ) -> None:
        self.settings = settings or ExactResolveSettings()
        self.model_config = model_config or ModelConfig()
        self._structures: dict[tuple, _Structure] = {}
        self._solvers: dict[tuple, Any] = {}
        self._last_ranges: tuple[tuple, dict[tuple[int, int], tuple[float, float]]] | None = None

    def model_for(self, instance: Instance) -> BookshelfModel:
        """The MIBLP this resolver uses for the instance's N and shelf."""
        return self._structure(instance).model

    def _structure(self, instance: Instance) -> _Structure:
        key = shelf_key(instance)
        if key not in self._structures:
            self._structures[key] = _Structure(BookshelfModel.for_instance(instance, self.model_config))
        return self._structures[key]

    # ---- what the candidate fixes ----
    def fix(self, instance: Instance, guess: np.ndarray) -> dict[str, Any]:
        """The modes, rotations and normals the re-solve fixes for ``guess`` (also a solve's ``extras``).

        Returns:
            ``modes`` (mode name per book, stored then in hand), ``z`` (one-hot, layout order),
            ``theta`` (rad per book), ``clipped`` (books whose θ was moved into its mode's range),
            ``normals`` (n_pairs, 2) and ``normal_sources`` (per pair: "lean_face",
            "neighbour_face", "mix", "vertices", "guess", or "default" = (1, 0) when no axis was
            finite).

        Raises:
            ValueError: ``guess`` is not a finite vector of the model's length.
        """
        st = self._structure(instance)
        x = st.model.check_x(guess)
        modes, z, picks = _strongest_modes(st, x)
        raw = np.arctan2(x[st.rot[:, 2]], x[st.rot[:, 0]])
        thetas = clip_angles(raw, *self._angle_ranges(st, instance, picks))
        clipped = np.nonzero(thetas != raw)[0].tolist()
        normals, sources = self._normals(st, instance, x, modes, thetas)
        return {
            "modes": modes,
            "z": z,
            "theta": thetas,
            "clipped": tuple(clipped),
            "normals": normals,
            "normal_sources": tuple(sources),
        }

    def _angle_ranges(
        self, st: _Structure, instance: Instance, picks: list[int]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Each body's θ bounds (:func:`mode_angle_range`) in its picked mode (an index into its
        modes) on this instance. Kept for the last instance: its candidates share them."""
        key = (id(st), instance.sizes.tobytes())
        if self._last_ranges is None or self._last_ranges[0] != key:
            self._last_ranges = (key, {})
        known = self._last_ranges[1]
        for b, m in enumerate(picks):
            if (b, m) not in known:
                known[b, m] = self._angle_range(st, instance, b, m)
        lo, hi = np.array([known[b, m] for b, m in enumerate(picks)]).T
        return lo, hi

    @staticmethod
    def _angle_range(st: _Structure, instance: Instance, b: int, m: int) -> tuple[float, float]:
        model, mode = st.model, st.mode_names[b][m]
        margin = model.config.lean_com_margin
        on_neighbour = (mode == "KL" and b > 0) or (mode == "KR" and b < model.n_books - 1)
        leaning = mode in ("KL", "KR") and (on_neighbour or margin is not None)
        min_lean = min_lean_angle(*instance.sizes[b], margin or 0.0) if leaning else 0.0
        rest_tilt = None
        if model.config.floor_offset is not None and mode in ("UP", "LL", "LR"):
            # a resting book within floor_offset of its height: tilting lifts its centre by
            # (half the side it turns over) · sin(tilt), which must stay inside the row
            half_side = instance.sizes[b][0 if mode == "UP" else 1] / 2
            room = 0.9 * (model.floor_offset - model.config.solver_margin)
            rest_tilt = float(np.arcsin(min(1.0, room / half_side)))
        return mode_angle_range(mode, model.config.angle_offset, min_lean, rest_tilt)

    def _normals(
        self, st: _Structure, instance: Instance, x: np.ndarray, modes: tuple[str, ...], thetas: np.ndarray
    ) -> tuple[np.ndarray, list[str]]:
        source = self.settings.normals
        with np.errstate(all="ignore"):  # far-off guesses may overflow: non-finite axes are dropped
            poses = np.empty((len(thetas), 3))
            poses[:, :2], poses[:, 2] = x[st.pos], thetas
            own_verts = vertices(instance.sizes, poses)
            mix = separating_axes(own_verts, st.pairs, st.axes)
            if source == "vertices":
                normals = separating_axes(x[st.vert], st.pairs, st.axes)
            elif source == "guess":
                a = x[st.normal]
                norm = np.linalg.norm(a, axis=1, keepdims=True)
                normals = np.where(norm > _MIN_NORM, a / np.maximum(norm, _MIN_NORM), np.nan)
            else:
                normals = mix.copy()
        sources = [source] * len(st.pairs)
        finite = np.isfinite(normals)
        for j in () if finite.all() else np.nonzero(~finite.all(axis=1))[0]:
            normals[j], sources[j] = mix[j], "mix"
            if not np.all(np.isfinite(normals[j])):
                normals[j], sources[j] = (1.0, 0.0), "default"
        if self.settings.lean_normals != "none" and ("KL" in modes or "KR" in modes):
            self._lean_normals(st, modes, thetas, own_verts, normals, sources, instance.sizes[:, 1])
        return normals, sources

    def _lean_normals(
        self,
        st: _Structure,
        modes: tuple[str, ...],
        thetas: np.ndarray,
        verts: np.ndarray,
        normals: np.ndarray,
        sources: list[str],
        heights: np.ndarray,
    ) -> None:
        """Set a_j of each lean contact pair, in place, to a face normal R(θ) e_x (left member on ≤)."""
        lay, last = st.model.layout, st.model.n_books - 1
        # KL after KR: when two books lean on each other (both rows then need parallel faces), the
        # lean-left book decides
        for i, mode in sorted(enumerate(modes[: st.model.n_books]), key=lambda t: t[1] == "KL"):
            if mode == "KR" and i < last:
                left, right, other = i, i + 1, i + 1
            elif mode == "KL" and i > 0:
                left, right, other = i - 1, i, i - 1
            else:
                continue
            j = lay.pair_of(left, right)
            own = np.array([np.cos(thetas[i]), np.sin(thetas[i])])
            nb = np.array([np.cos(thetas[other]), np.sin(thetas[other])])
            normals[j], sources[j] = own, "lean_face"
            if st.model.config.lean_support == "contact":
                # the physical rows fix which face carries the contact: the neighbour's when it
                # stands and is at least as tall (model._standing_support), else the leaning book's
                if modes[other] not in ("LL", "LR") and heights[other] >= heights[i]:
                    normals[j], sources[j] = nb, "neighbour_face"
            elif self.settings.lean_normals == "contact":
                # K1 / L1 put the left book's v1 and the right book's v4 on the line: at x they lie on
                # the leaning book's face, or on the neighbour's (x's corner rests on that face)
                d = verts[left, 0] - verts[right, 3]
                if np.all(np.isfinite(d)) and abs(nb @ d) < abs(own @ d) and abs(own @ d) > _CONTACT_TOL:
                    normals[j], sources[j] = nb, "neighbour_face"

    # ---- the solve ----
    def solve(self, instance: Instance, guess: np.ndarray, trial: int = 1) -> SolveResult:
        """Re-solve ``instance`` exactly with the modes, rotations and normals fixed from ``guess``.

        Args:
            instance: the problem.
            guess: a model vector x (``model_for(instance).layout.n_vars`` entries, z inside),
                from any solver or another instance's stored solution.
            trial: 1-based index of this candidate, copied into the result.

        Returns:
            A SolveResult; ``x`` is the full model vector (also when not found, if PIQP returned a
            finite point), ``extras`` holds :meth:`fix`'s record plus ``qp_residual`` and
            ``last_placement``.

        Raises:
            ValueError: ``guess`` has the wrong shape or a NaN / inf entry.
        """
        start = time.perf_counter()
        st = self._structure(instance)
        model, lay = st.model, st.model.layout
        fixed = self.fix(instance, guess)
        theta = instance.theta
        x = np.zeros(lay.n_vars)
        c, s = np.cos(fixed["theta"]), np.sin(fixed["theta"])
        x[st.rot[:, 0]], x[st.rot[:, 1]], x[st.rot[:, 2]], x[st.rot[:, 3]] = c, -s, s, c
        x[st.normal] = fixed["normals"]
        x[lay.z_slice] = fixed["z"]
        a_eq, a_in, g0, q = st.coefficient_values(x[st.fixed], theta, copy=False)  # used before the next
        # rows of modes that are off are dropped: kept in PIQP's pattern as 0 ≤ 1 (zero coefficients)
        on, on_nz, const_on = st.pattern(fixed["z"])
        b_eq = st.lb[st.eq_rows] - g0[st.eq_rows]
        h_l = np.where(on, st.lb[st.ineq_rows] - g0[st.ineq_rows], -np.inf)
        h_u = np.where(on, st.ub[st.ineq_rows] - g0[st.ineq_rows], 1.0)
        A_eq, G = st.A_eq, st.G
        A_eq.data[:] = a_eq
        G.data[:] = np.where(on_nz, a_in, 0.0)
        status, u, solver_time, iters = self._piqp(instance, st, q, A_eq, b_eq, G, h_l, h_u)
        finite = bool(np.isfinite(u).all())
        residual = exact = np.inf
        if finite:
            x[st.free] = u
            gu = G @ u
            rows = max(
                np.max(np.abs(A_eq @ u - b_eq), initial=0.0),
                np.max(np.maximum(h_l - gu, gu - h_u), initial=0.0),
                np.max(
                    np.maximum(st.lb[const_on] - g0[const_on], g0[const_on] - st.ub[const_on]), initial=0.0
                ),
            )
            bounds = np.max(np.maximum(st.x_lb - u, u - st.x_ub), initial=0.0)
            residual = float(max(rows, bounds - self.settings.bound_slack))  # the QP's own rows and bounds
            exact = float(max(rows, bounds))  # the MIBLP's: its rows at x, unwidened bounds
        found = status == "solved" and residual <= self.settings.feas_tol
        placement = objective = worst = None
        violations: dict[str, float] = {}
        if finite:
            placement = np.empty((lay.n_bodies, 3))
            placement[:, :2], placement[:, 2] = x[st.pos], np.arctan2(x[st.rot[:, 2]], x[st.rot[:, 0]])
            objective = float(model.objective(x, theta))
            worst = exact
            if self.settings.exact_violations:
                violations = model.max_violation(x, theta)
                worst = max(v for k, v in violations.items() if k in FAMILIES)
        return SolveResult(
            found,
            placement if found else None,
            objective if found else None,
            status,
            trials=trial,
            wall_time=time.perf_counter() - start,
            solver_time=solver_time,
            binaries=fixed["z"].astype(np.int8),
            x=x if finite else None,
            max_violation=worst,
            violations=violations,
            iterations=iters,
            extras={**fixed, "qp_residual": residual, "last_placement": placement},
        )

    def _piqp(
        self,
        instance: Instance,
        st: _Structure,
        q: np.ndarray,
        A_eq: sp.csc_matrix,
        b_eq: np.ndarray,
        G: sp.csc_matrix,
        h_l: np.ndarray,
        h_u: np.ndarray,
    ) -> tuple[str, np.ndarray, float, int]:
        key = shelf_key(instance)
        qp = self._solvers.get(key)
        if qp is None:
            options: dict[str, Any] = {"kkt_solver": self.settings.kkt_solver}
            if self.settings.max_iter is not None:
                options["max_iter"] = self.settings.max_iter
            qp = self._solvers[key] = PersistentPIQP(
                {**options, **self.settings.backend_options}, "the exact re-solve", update_bounds=False
            )
        slack = self.settings.bound_slack
        return qp.solve(st.P_upper, q, A_eq, b_eq, G, h_l, h_u, st.x_lb - slack, st.x_ub + slack)


def clip_angle(theta: float, lo: float, hi: float) -> float:
    """The angle in [lo, hi] nearest to θ or to θ ± π: a rectangle is π-symmetric, so a book at
    θ = −π/2 is the one at π/2, and the mode decides which of the two its rows need."""
    return float(clip_angles(np.array([theta], dtype=float), np.array([lo]), np.array([hi]))[0])


def clip_angles(theta: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """:func:`clip_angle` of each entry: of θ, θ − π and θ + π clipped into [lo, hi], the first
    that moves least."""
    cand = theta[:, None] + _HALF_TURNS
    clipped = np.minimum(np.maximum(cand, lo[:, None]), hi[:, None])
    pick = np.abs(clipped - cand).argmin(axis=1)
    return clipped[np.arange(len(theta)), pick]


_HALF_TURNS = np.array([0.0, -np.pi, np.pi])


def min_lean_angle(width: float, height: float, margin: float = 0.0) -> float:
    """The least tilt (rad) at which a W × H book's centre sits ``margin`` px past its floor pivot.

    The lever is (H/2) sin φ − (W/2) cos φ = r sin(φ − α) with α = atan(W/H), r = the half diagonal,
    so K2's x_i ≤ v3.x − margin (L2 mirrored) is φ ≥ α + asin(margin / r).
    """
    r = float(np.hypot(width, height)) / 2
    return float(np.arctan2(width, height) + np.arcsin(min(margin / r, 1.0)))


def mode_angle_range(
    mode: str, angle_offset: float, min_lean: float = 0.0, rest_tilt: float | None = None
) -> tuple[float, float]:
    """θ range (rad) of a mode within [−π/2, π/2], from the rows H–L of :mod:`solvers.model`.

    UP |sin θ| ≤ ε_θ; LL sin θ ≥ 1 − ε_θ; LR sin θ ≤ −1 + ε_θ (H1–J1); KL θ ≥ 0, KR θ ≤ 0 (K3 /
    L3). ``min_lean`` = atan(W/H) for a book leaning on a neighbour: with R fixed, K2's
    x_i ≤ v3.x (L2's v2.x ≤ x_i) is exactly tan |θ| ≥ W/H, and an MPCC's cheapest lean sits on
    that bound. ``rest_tilt`` (rad) narrows UP, LL and LR to that tilt from straight (the physical
    model's floor rows). Bounds other than 0 and ±π/2 are pulled inwards by ``_ANGLE_MARGIN`` so the
    rows hold after rounding instead of failing by 1e-9.
    """
    half = np.pi / 2
    upright = max(float(np.arcsin(angle_offset)) - _ANGLE_MARGIN, 0.0)
    lying = min(float(np.arcsin(1 - angle_offset)) + _ANGLE_MARGIN, half)
    lean = min(min_lean + _ANGLE_MARGIN, half) if min_lean > 0 else 0.0
    if rest_tilt is not None:  # the physical model's floor rows keep resting books straighter
        upright, lying = min(upright, rest_tilt), max(lying, half - rest_tilt)
    ranges = {
        "UP": (-upright, upright),
        "LL": (lying, half),
        "LR": (-half, -lying),
        "KL": (lean, half),
        "KR": (-half, -lean),
    }
    if mode not in ranges:
        raise ValueError(f"unknown mode {mode!r}; known: {tuple(ranges)}")
    return ranges[mode]


def _strongest_modes(st: _Structure, x: np.ndarray) -> tuple[tuple[str, ...], np.ndarray, list[int]]:
    """``Layout.strongest_modes`` on the structure's index arrays (the same picks, ties included),
    and each body's pick as an index into its modes."""
    values = np.where(st.mode_pad, -np.inf, x[st.mode_matrix])
    picks = values.argmax(axis=1)
    z = np.zeros(st.model.layout.n_binaries)
    z[st.mode_matrix[st.bodies, picks] - st.model.layout.z_start] = 1.0
    picks = picks.tolist()
    return tuple([names[p] for names, p in zip(st.mode_names, picks, strict=True)]), z, picks


class AxisCandidates(NamedTuple):
    """:func:`separating_axes`' 16 candidate axes of each of P pairs (l, r), as (P, 16) index arrays
    in the order l's four edge normals, their negatives, r's, theirs: ``axis`` the flat edge index
    (4·book + edge) of the candidate's normal, ``low`` / ``high`` the books whose projections give
    its gap min aᵀv_low − max aᵀv_high (r then l for a normal as it is, l then r negated), ``sign``
    the normal's orientation."""

    axis: np.ndarray
    low: np.ndarray
    high: np.ndarray
    sign: np.ndarray


def axis_candidates(pairs: np.ndarray) -> AxisCandidates:
    """The :class:`AxisCandidates` of ``pairs`` ((P, 2) book indices, left then right)."""
    pairs = np.asarray(pairs)
    book = np.repeat(pairs, 8, axis=1)  # l eight times, then r
    edge = np.tile(np.arange(4), 4)
    sign = np.broadcast_to(np.repeat([1.0, -1.0, 1.0, -1.0], 4), book.shape)
    left, right = np.repeat(pairs[:, :1], 16, axis=1), np.repeat(pairs[:, 1:], 16, axis=1)
    plus = sign > 0
    return AxisCandidates(
        (4 * book + edge).astype(np.intp), np.where(plus, right, left), np.where(plus, left, right), sign
    )


_NEXT_CORNER = np.array([1, 2, 3, 0])


def separating_axes(
    verts: np.ndarray, pairs: np.ndarray, candidates: AxisCandidates | None = None
) -> np.ndarray:
    """Unit normal a per pair (l, r) with the largest gap min aᵀv_r − max aᵀv_l over edge normals.

    The vectorised :func:`solvers.guesses.separating_line` (the same candidates in the same order:
    l's edge normals, their negatives, then r's): the gap is positive iff the convex polygons are
    disjoint, and overlapping ones get the axis of least penetration. Edges shorter than 1e-9 and
    non-finite gaps are skipped; a pair with no candidate left gets NaN. Every book's corners are
    projected once on every book's edge normals; a negated normal's gap is read off the same
    projections (min over −a is −max over a).

    Args:
        verts: (B, 4, 2) polygon corners per book.
        pairs: (P, 2) book indices (left, right).
        candidates: :func:`axis_candidates` of ``pairs``, when the caller keeps it.

    Returns:
        (P, 2) normals.
    """
    cand = candidates if candidates is not None else axis_candidates(pairs)
    edges = verts[:, _NEXT_CORNER] - verts
    normal = np.empty_like(edges)
    normal[..., 0] = -edges[..., 1]
    normal[..., 1] = edges[..., 0]
    length = np.sqrt(normal[..., 0] * normal[..., 0] + normal[..., 1] * normal[..., 1])
    ok = length > _MIN_NORM
    normal /= np.where(ok, length, 1.0)[..., None]
    flat = normal.reshape(-1, 2)
    proj = verts[..., :1] * flat[:, 0] + verts[..., 1:] * flat[:, 1]  # (B, 4 corners, 4B normals)
    hi, lo = proj.max(axis=1), proj.min(axis=1)
    gap = lo[cand.low, cand.axis] - hi[cand.high, cand.axis]  # (P, 16)
    gap[~(ok.reshape(-1)[cand.axis] & np.isfinite(gap))] = -np.inf
    best = gap.argmax(axis=1)
    rows = np.arange(len(gap))
    out = cand.sign[rows, best, None] * flat[cand.axis[rows, best]]
    out[~np.isfinite(gap[rows, best])] = np.nan
    return out
