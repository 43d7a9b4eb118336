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

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from bookshelf_env.instance import Instance
from solvers.miqp import BinaryLayout, GridConfig, Poly, bilinear_monomials, poly_rows
from solvers.model import FAMILIES, BookshelfModel, ModelConfig, shelf_key
from solvers.result import SolveResult

PERSISTENT_BACKENDS = ("piqp", "osqp")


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
    # also run solvers.polish.ExactPolisher (IPOPT, exact rows, modes fixed) on a found point; its
    # SolveResult goes to extras["polished"], the result itself stays the raw QP point
    polish: bool = False

    def __post_init__(self) -> None:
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


class _Structure:
    """Everything about the pinned QP that depends on N, the shelf and the grids but not on Θ or y."""

    def __init__(self, model: BookshelfModel, grid: GridConfig, form: str = "corners") -> None:
        self.model, lay = model, model.layout
        self.bl = BinaryLayout(model, grid)
        families = tuple(f for f in FAMILIES if f not in ("B", "D", "G"))  # B, D bounds; G checked
        rows = poly_rows(model, None, families)  # Θ symbolic: entries n_vars + k
        mono = bilinear_monomials(model, self.bl, rows)
        nx, nv, n_th = lay.z_start, lay.n_vars, model.theta_size
        self.nx, self.squares, self.products = nx, mono.squares, mono.products
        sq_col = {i: nx + s for s, i in enumerate(self.squares)}
        lam0 = nx + len(self.squares)
        self.form, width = form, (4 if form == "corners" else 1)
        prod_col = {p: lam0 + width * k for k, p in enumerate(self.products)}
        self.n = lam0 + width * len(self.products)
        self.lam_start = lam0
        # θ-monomials (affine here, but any polynomial in Θ is evaluated): index 0 is the constant 1
        th_mono: dict[tuple[int, ...], int] = {(): 0}

        def th_index(key: tuple[int, ...]) -> int:
            return th_mono.setdefault(tuple(k - nv for k in key), len(th_mono))

        # COO entries: (row, col, kind, payload); kinds: "lin" (θ-polynomial coefficient), "const",
        # "lam" (product k, corner c, scale), "chord" (square s), "hull_a"/"hull_v" (k, c)
        ent_r, ent_c = [], []
        lin_src: list[tuple[int, int, float]] = []  # (entry, θ-monomial, coefficient)
        const_val: dict[int, float] = {}
        lam_ent: list[tuple[int, int, int, float]] = []  # (entry, product, corner, scale)
        self.row_lb, self.row_ub, self.row_z = [], [], []
        row_const: list[tuple[int, int, float]] = []  # (row, θ-monomial, coefficient)
        row_zcoef: list[float] = []

        def entry(r: int, c: int) -> int:
            ent_r.append(r)
            ent_c.append(c)
            return len(ent_r) - 1

        for r, (_, label, terms, lb, ub) in enumerate(rows):
            zs, lin = [], {}
            zc = 0.0
            for key, coef in terms.items():
                xk = tuple(i for i in key if i < nx)
                zk = tuple(i for i in key if nx <= i < nv)
                tk = tuple(i for i in key if i >= nv)
                if zk:
                    if len(zk) > 1 or xk or tk:
                        raise NotImplementedError(f"row {label}: z enters as {key}")
                    zs.append(zk[0])
                    zc += coef
                elif not xk:
                    row_const.append((r, th_index(tk), coef))
                elif len(xk) == 1:
                    lin.setdefault(xk[0], []).append((th_index(tk), coef))
                elif tk:
                    raise NotImplementedError(f"row {label}: bilinear term {key} with a Θ coefficient")
                elif xk[0] == xk[1]:
                    const_val[entry(r, sq_col[xk[0]])] = coef
                else:
                    p = xk if xk in prod_col else (xk[1], xk[0])
                    if form == "corners":
                        for c in range(4):
                            lam_ent.append((entry(r, prod_col[p] + c), self.products.index(p), c, coef))
                    else:
                        const_val[entry(r, prod_col[p])] = coef
            for i, srcs in lin.items():
                e = entry(r, i)
                lin_src += [(e, t, coef) for t, coef in srcs]
            if len(set(zs)) > 1:
                raise NotImplementedError(f"row {label}: more than one mode binary")
            self.row_z.append(zs[0] - nx if zs else -1)
            row_zcoef.append(zc)
            self.row_lb.append(lb)
            self.row_ub.append(ub)
        n_model_rows = len(rows)
        # ---- chords: σ_s − (l + u) ξ = −l u ----
        chord_ent = []
        for s, i in enumerate(self.squares):
            r = n_model_rows + s
            const_val[entry(r, sq_col[i])] = 1.0
            chord_ent.append(entry(r, i))
        r0 = n_model_rows + len(self.squares)
        hull_a, hull_v, env = [], [], []
        if form == "corners":
            # ---- hull of the selected cell: a = Σλ a_c, v = Σλ v_c, Σλ = 1 ----
            for k, (ia, iv) in enumerate(self.products):
                ra, rv, r1 = r0 + 3 * k, r0 + 3 * k + 1, r0 + 3 * k + 2
                const_val[entry(ra, ia)] = 1.0
                const_val[entry(rv, iv)] = 1.0
                for c in range(4):
                    hull_a.append((entry(ra, prod_col[(ia, iv)] + c), k, c))
                    hull_v.append((entry(rv, prod_col[(ia, iv)] + c), k, c))
                    const_val[entry(r1, prod_col[(ia, iv)] + c)] = 1.0
            self.m = r0 + 3 * len(self.products)
        else:
            # ---- McCormick envelope of the selected cell (the same set: the hull of a·v on a box) ----
            for k, (ia, iv) in enumerate(self.products):
                for e in range(4):
                    r = r0 + 4 * k + e
                    const_val[entry(r, prod_col[(ia, iv)])] = 1.0
                    env.append((entry(r, ia), entry(r, iv)))
            self.m = r0 + 4 * len(self.products)
        self.n_model_rows, self.r_hull = n_model_rows, r0
        # ---- index arrays for fast value updates ----
        n_ent = len(ent_r)
        self.n_th_mono = len(th_mono)
        self.th_mono = sorted(th_mono, key=th_mono.get)
        e, t, c = (np.array(v, dtype=float) for v in zip(*lin_src, strict=True))
        self.lin_map = sp.csr_matrix((c, (e.astype(int), t.astype(int))), shape=(n_ent, self.n_th_mono))
        rr, tt, cc = zip(*row_const, strict=True) if row_const else ((), (), ())
        self.const_map = sp.csr_matrix(
            (np.array(cc, float), (np.array(rr, int), np.array(tt, int))),
            shape=(n_model_rows, self.n_th_mono),
        )
        self.const_entries = np.array(list(const_val), dtype=int)
        self.const_values = np.array(list(const_val.values()))
        self.lam_e = np.array([x[0] for x in lam_ent], dtype=int)
        self.lam_k = np.array([x[1] for x in lam_ent], dtype=int)
        self.lam_c = np.array([x[2] for x in lam_ent], dtype=int)
        self.lam_s = np.array([x[3] for x in lam_ent])
        self.chord_e = np.array(chord_ent, dtype=int)
        self.hull_a = np.array(hull_a, dtype=int)
        self.hull_v = np.array(hull_v, dtype=int)
        self.env = np.array(env, dtype=int).reshape(-1, 4, 2)  # (product, row e, a / v entry)
        self.row_lb, self.row_ub = np.array(self.row_lb), np.array(self.row_ub)
        self.row_z, self.row_zcoef = np.array(self.row_z), np.array(row_zcoef)
        self.row_eq = np.zeros(self.m, dtype=bool)
        self.row_eq[:n_model_rows] = (self.row_lb == self.row_ub) & (self.row_z < 0)
        self.row_eq[n_model_rows:r0] = True  # chords
        self.row_eq[r0:] = form == "corners"  # hull equalities; envelope rows are inequalities
        assert not np.any(self.row_eq[:n_model_rows] & (self.row_z >= 0)), "mode rows are one-sided"
        # CSC pattern of the full row block and the permutation COO entry -> CSC data slot
        coo = sp.coo_matrix((np.arange(1, n_ent + 1, dtype=float), (ent_r, ent_c)), shape=(self.m, self.n))
        csc = coo.tocsc()
        assert csc.nnz == n_ent, "every (row, column) entry is unique"
        self.pattern = csc
        self.perm = csc.data.astype(int) - 1  # csc.data[s] = coo data of entry perm[s]
        # the split into equality rows (PIQP A) and inequality rows (PIQP G)
        eq_rows, ineq_rows = np.nonzero(self.row_eq)[0], np.nonzero(~self.row_eq)[0]
        self.eq_rows, self.ineq_rows = eq_rows, ineq_rows
        # fixed patterns of the row blocks each backend takes, with maps from the full CSC data: a
        # backend updated in place must get exactly its setup pattern, explicit zeros included
        # (an exact 0 corner value is common: v grid edges at 0)
        tagged = sp.csc_matrix(
            (np.arange(1, n_ent + 1, dtype=float), csc.indices, csc.indptr), shape=csc.shape
        )
        self.blocks = {}
        self._block_cache: dict[str, tuple] = {}
        self._full: sp.csc_matrix | None = None
        box = sp.eye(self.n, format="csc")[self.box_cols_for(form, nx, lam0)]
        for name, mat in (
            ("eq", tagged[eq_rows]),
            ("ineq", tagged[ineq_rows]),
            ("osqp", sp.vstack([tagged, -box], format="csc")),
        ):
            mat = mat.tocsc()
            mat.sort_indices()
            src = mat.data.astype(int)  # > 0: full-data slot + 1; < 0: a bound row (value 1)
            self.blocks[name] = (mat.indices.copy(), mat.indptr.copy(), mat.shape, src)
        # gridded scalar boxes: variable -> group, table
        self.box_vars = np.array(sorted(self.bl.var_boxes), dtype=int)
        self.box_group = np.array([self.bl.var_boxes[v][0] for v in self.box_vars], dtype=int)
        width = max(len(self.bl.var_boxes[v][1]) for v in self.box_vars)
        self.box_table = np.full((len(self.box_vars), width, 2), np.nan)
        for k, v in enumerate(self.box_vars):
            tab = self.bl.var_boxes[v][1]
            self.box_table[k, : len(tab)] = tab
        self.box_pos = {int(v): k for k, v in enumerate(self.box_vars)}
        self.sq_box = np.array([self.box_pos[i] for i in self.squares], dtype=int)
        self.pa_box = np.array([self.box_pos[a] for a, _ in self.products], dtype=int)
        self.pv_box = np.array([self.box_pos[v] for _, v in self.products], dtype=int)
        self.box_var_box = np.array([self.box_pos[int(v)] for v in self.box_vars], dtype=int)
        # objective: P constant (diagonal), q affine in (Θx, Θy, cos θ0)
        f = model.objective([Poly.var(i) for i in range(nv)], np.zeros(n_th)).clean()
        self.P = sp.diags(np.array([2 * f.get((i, i), 0.0) for i in range(self.n)])).tocsc()
        self.P_upper = sp.triu(self.P, format="csc")
        lb, ub = model.bounds()
        n_aux = self.n - lam0
        free = np.full(len(self.squares), np.inf)
        lam_lb = np.zeros(n_aux) if form == "corners" else np.full(n_aux, -np.inf)
        lam_ub = np.ones(n_aux) if form == "corners" else np.full(n_aux, np.inf)
        self.x_lb = np.concatenate([lb[:nx], -free, lam_lb])
        self.x_ub = np.concatenate([ub[:nx], free, lam_ub])
        self.box_cols = self.box_cols_for(form, nx, lam0)

    def product_value(self, u: np.ndarray, k: int, cell: tuple[float, float, float, float]) -> float:
        """ω of product k at the QP point u; ``cell`` = (a_lo, a_hi, v_lo, v_hi) of its selected cell."""
        if self.form == "envelope":
            return float(u[self.lam_start + k])
        al, ah, vl, vh = cell
        lam = u[self.lam_start + 4 * k : self.lam_start + 4 * k + 4]
        return float(lam @ np.array([al * vl, al * vh, ah * vl, ah * vh]))

    def box_cols_for(self, form: str, nx: int, lam0: int) -> np.ndarray:
        """Columns with finite bounds (OSQP has no variable bounds: they become rows)."""
        return np.concatenate([np.arange(nx), np.arange(lam0, self.n) if form == "corners" else []]).astype(
            int
        )

    def block(self, name: str, a_data: np.ndarray) -> sp.csc_matrix:
        """The named row block with the values of the full CSC data ``a_data`` (a reused matrix)."""
        if name not in self._block_cache:
            indices, indptr, shape, src = self.blocks[name]
            mat = sp.csc_matrix((np.ones(len(src)), indices, indptr), shape=shape)
            self._block_cache[name] = (mat, src > 0, src[src > 0] - 1)
        mat, from_a, slots = self._block_cache[name]
        mat.data[from_a] = a_data[slots]
        return mat

    def full(self, a_data: np.ndarray) -> sp.csc_matrix:
        """The whole row block A with values ``a_data`` (a reused matrix)."""
        if self._full is None:
            self._full = sp.csc_matrix((a_data.copy(), self.pattern.indices, self.pattern.indptr),
                                       shape=self.pattern.shape)  # fmt: skip
        self._full.data[:] = a_data
        return self._full

    def theta_monomials(self, theta: np.ndarray) -> np.ndarray:
        return np.array([np.prod(theta[list(k)]) if k else 1.0 for k in self.th_mono])

    def linear_cost(self, theta: np.ndarray) -> np.ndarray:
        f = self.model.objective([Poly.var(i) for i in range(self.model.layout.n_vars)], theta).clean()
        q = np.zeros(self.n)
        for key, c in f.items():
            if len(key) == 1:
                q[key[0]] = c
        return q


@dataclass
class _Data:
    """Numeric QP data of one (Θ, y): full row block A (CSC values), bounds, cost."""

    A_data: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    q: np.ndarray
    z: np.ndarray


class PinnedQP:
    """Algorithm 2's pinned QP; ``solve(instance, binaries) -> SolveResult`` (found = QP-feasible).

    One backend object per (N, shelf) is kept and updated in place. A candidate whose mode bits
    are not one-hot per book is rejected without a solve (status ``"invalid_modes"``).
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
        self._structures: dict[tuple, _Structure] = {}
        self._backends: dict[tuple, Any] = {}
        self._theta_cache: dict[tuple, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._polisher: Any = None

    # ---- structure and per-instance data ----
    def structure(self, instance: Instance) -> _Structure:
        key = shelf_key(instance)
        if key not in self._structures:
            self._structures[key] = _Structure(
                BookshelfModel.for_instance(instance, self.model_config),
                self.grid,
                self.settings.product_form,
            )
        return self._structures[key]

    def binary_layout(self, instance: Instance) -> BinaryLayout:
        return self.structure(instance).bl

    def _theta_part(self, st: _Structure, theta: np.ndarray):
        tk = (id(st), theta.tobytes())
        if tk not in self._theta_cache:
            if len(self._theta_cache) > 64:
                self._theta_cache.clear()
            mono = st.theta_monomials(theta)
            lin_vals = st.lin_map @ mono  # per COO entry: θ-dependent coefficients
            consts = st.const_map @ mono  # per model row
            self._theta_cache[tk] = (lin_vals, consts, st.linear_cost(theta), mono)
        return self._theta_cache[tk]

    def data(self, instance: Instance, binaries: np.ndarray) -> _Data | str:
        """QP data for a candidate, or a status string if the candidate is invalid on its face."""
        st = self.structure(instance)
        y = np.asarray(binaries)
        if y.shape != (st.bl.n_bits,):
            raise ValueError(
                f"binaries must have shape ({st.bl.n_bits},) for N = {instance.n_books}, got {y.shape}"
            )
        if not np.all((y == 0) | (y == 1)):
            raise ValueError("binaries must be 0/1")
        lay = st.model.layout
        z = y[: st.bl.n_z].astype(float)
        for b in range(lay.n_bodies):
            if sum(z[lay.z(b, m) - lay.z_start] for m in lay.modes(b)) != 1:
                return "invalid_modes"
        lin_vals, consts, q, _ = self._theta_part(st, instance.theta)
        qsec = st.bl.sections(y)
        boxes = st.box_table[np.arange(len(st.box_vars)), qsec[st.box_group]]  # (n_box, 2)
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
        zon = np.where(st.row_z >= 0, z[np.maximum(st.row_z, 0)], 1.0)
        shift = consts + st.row_zcoef * 1.0  # value of the z part when the mode is on
        lo[:nmr] = np.where(zon > 0.5, st.row_lb - shift, -np.inf)
        hi[:nmr] = np.where(zon > 0.5, st.row_ub - shift, np.inf)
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
        return _Data(vals[st.perm], lo, hi, x_lb, x_ub, q, z)

    # ---- backends ----
    def _solve_backend(
        self, key: tuple, st: _Structure, d: _Data
    ) -> tuple[str, np.ndarray | None, float, int]:
        backend, opts = self.settings.backend, dict(self.settings.backend_options)
        if backend == "piqp":
            import piqp

            Aeq, G = st.block("eq", d.A_data), st.block("ineq", d.A_data)
            # an inactive mode row keeps its pattern (explicit zeros) and becomes 0 ≤ 1: PIQP warns
            # on rows infinite on both sides, and a big-M bound instead costs interior-point iterations
            h_l, h_u = d.lo[st.ineq_rows].copy(), d.hi[st.ineq_rows].copy()
            off = ~(np.isfinite(h_l) | np.isfinite(h_u))
            if off.any():
                G.data[off[G.indices]] = 0.0
                h_u[off] = 1.0
            solver = self._backends.get(key)
            if solver is None:
                solver = piqp.SparseSolver()
                solver.settings.verbose = False
                for k, v in opts.items():
                    setattr(solver.settings, k, v)
                solver.setup(st.P_upper, d.q, Aeq, d.lo[st.eq_rows], G, h_l, h_u, d.x_lb, d.x_ub)
                self._backends[key] = solver
            else:
                solver.update(
                    c=d.q,
                    A=Aeq,
                    b=d.lo[st.eq_rows],
                    G=G,
                    h_l=h_l,
                    h_u=h_u,
                    x_l=d.x_lb,
                    x_u=d.x_ub,
                )
            status = solver.solve()
            res = solver.result
            name = str(status).split(".")[-1].lower().replace("piqp_", "")
            return name, np.array(res.x), float(res.info.run_time), int(res.info.iter)
        if backend == "osqp":
            import osqp

            Afull = st.block("osqp", d.A_data)
            lo = np.concatenate([d.lo, d.x_lb[st.box_cols]])
            hi = np.concatenate([d.hi, d.x_ub[st.box_cols]])
            solver = self._backends.get(key)
            if solver is None:
                solver = osqp.OSQP()
                settings = {
                    "verbose": False,
                    "eps_abs": 1e-6,
                    "eps_rel": 1e-6,
                    "max_iter": 20000,
                    "polishing": True,
                    "warm_starting": self.settings.warm_start,
                }
                settings.update(opts)
                solver.setup(st.P_upper, d.q, Afull, lo, hi, **settings)
                self._backends[key] = solver
            else:
                # same pattern every call (bound rows keep their 1s), so the data are in setup's order
                solver.update(q=d.q, l=lo, u=hi, Ax=Afull.data)
            res = solver.solve()
            return (
                str(res.info.status).lower(),
                (None if res.x is None else np.array(res.x)),
                float(res.info.run_time),
                int(res.info.iter),
            )
        # qpsolvers: rebuilt per call; rows with an infinite side are dropped
        import qpsolvers

        A = st.full(d.A_data).copy()
        eq = st.eq_rows
        up = [r for r in st.ineq_rows if np.isfinite(d.hi[r])]
        dn = [r for r in st.ineq_rows if np.isfinite(d.lo[r])]
        G = sp.vstack([A[up], -A[dn]], format="csc")
        h = np.concatenate([d.hi[up], -d.lo[dn]])
        prob = qpsolvers.Problem(st.P, d.q, G, h, A[eq], d.lo[eq], d.x_lb, d.x_ub)
        solver_name = backend.split(":", 1)[1]
        t0 = time.perf_counter()
        sol = qpsolvers.solve_problem(prob, solver=solver_name, **opts)
        elapsed = time.perf_counter() - t0
        status = "solved" if sol.found else "not found"
        return status, (None if sol.x is None else np.asarray(sol.x)), elapsed, 0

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
        status, u, solver_time, iters = self._solve_backend(key, st, d)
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
                worst = max(v for k, v in violations.items() if k in FAMILIES)
        extras: dict[str, Any] = {"qp_residual": float(residual), "last_placement": placement, "u": u}
        if found and self.settings.polish:
            if self._polisher is None:
                from solvers.polish import ExactPolisher

                self._polisher = ExactPolisher(model_config=self.model_config)
            extras["polished"] = self._polisher.polish(instance, x, trial=trial)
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
    def residual(st: _Structure, d: _Data, u: np.ndarray) -> float:
        """Largest violation of the QP's rows and bounds at u."""
        r = st.full(d.A_data) @ u
        with np.errstate(invalid="ignore"):
            viol = np.concatenate([d.lo - r, r - d.hi, d.x_lb - u, u - d.x_ub])
        return float(np.nanmax(np.maximum(viol, 0.0), initial=0.0))
