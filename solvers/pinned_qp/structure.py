"""The pinned QP's structure: every matrix entry, bound and cost that depends on N, the shelf and the
grids, with maps from (Θ, binaries) to values so a kept backend object is only updated (formulation.md §5.5).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from solvers.model import FAMILIES, BookshelfModel, gate_table
from solvers.relaxation import BinaryLayout, GridConfig, Poly, bilinear_monomials, poly_rows


class QPStructure:
    """Everything about the pinned QP that depends on N, the shelf and the grids but not on Θ or y."""

    def __init__(self, model: BookshelfModel, grid: GridConfig, form: str = "corners") -> None:
        self.model, lay = model, model.layout
        self.bl = BinaryLayout(model, grid)
        # each book's mode binaries (indices into z), book after book, for the one-mode-per-book check
        groups = [[lay.z(b, m) - lay.z_start for m in lay.modes(b)] for b in range(lay.n_bodies)]
        self.mode_order = np.concatenate(groups)
        self.mode_starts = np.cumsum([0] + [len(g) for g in groups[:-1]])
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
        self.row_lb, self.row_ub = [], []
        row_const: list[tuple[int, int, float]] = []  # (row, θ-monomial, coefficient)
        row_zcoef: list[float] = []  # the rows' z part where every gate literal holds

        def entry(r: int, c: int) -> int:
            ent_r.append(r)
            ent_c.append(c)
            return len(ent_r) - 1

        for r, (_, label, terms, lb, ub, gate) in enumerate(rows):
            lin = {}
            zc = 0.0
            required = dict(gate)
            for key, coef in terms.items():
                xk = tuple(i for i in key if i < nx)
                zk = tuple(i for i in key if nx <= i < nv)
                tk = tuple(i for i in key if i >= nv)
                if zk:
                    if len(zk) > 1 or xk or tk:
                        raise NotImplementedError(f"row {label}: z enters as {key}")
                    if zk[0] not in required:
                        raise NotImplementedError(f"row {label}: z {zk[0]} is not in the row's gate")
                    zc += coef * required[zk[0]]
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
        self.row_zcoef = np.array(row_zcoef)
        # gate literals (model.gate_table): a row is enforced when z[gate_z] == gate_req everywhere
        self.gate_z, self.gate_req = gate_table([row.gate for row in rows], nx)
        gated = np.any(self.gate_z >= 0, axis=1)
        # model rows with no variable (a rule on the modes alone, e.g. model K5): checked, not solved
        has_entry = np.zeros(n_model_rows, dtype=bool)
        has_entry[[r for r in ent_r if r < n_model_rows]] = True
        self.mode_only_rows = np.nonzero(~has_entry)[0]
        self.row_eq = np.zeros(self.m, dtype=bool)
        self.row_eq[:n_model_rows] = (self.row_lb == self.row_ub) & ~gated
        self.row_eq[n_model_rows:r0] = True  # chords
        self.row_eq[r0:] = form == "corners"  # hull equalities; envelope rows are inequalities
        assert not np.any((self.row_lb == self.row_ub) & gated), "mode rows are one-sided"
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
        # per gridded scalar: its group's kind ("theta", "a", "v") and the hull of all its sections,
        # the box it gets when its group is not pinned
        kinds = [self.bl.groups[g].name.split(".")[0].rstrip("01") for g in self.box_group]
        self.box_kind = np.array(kinds)
        self.box_hull = np.stack(
            [np.nanmin(self.box_table[:, :, 0], axis=1), np.nanmax(self.box_table[:, :, 1], axis=1)], axis=1
        )
        self._free: dict[tuple[str, ...], np.ndarray] = {}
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

    def free_mask(self, pinned: tuple[str, ...]) -> np.ndarray:
        """Mask of the gridded scalars whose group kind is not in ``pinned``."""
        if pinned not in self._free:
            self._free[pinned] = ~np.isin(self.box_kind, [k for k in pinned if k != "modes"])
        return self._free[pinned]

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
class QPData:
    """Numeric QP data of one (Θ, y): full row block A (CSC values), bounds, cost."""

    A_data: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    x_lb: np.ndarray
    x_ub: np.ndarray
    q: np.ndarray
    z: np.ndarray
    boxes: np.ndarray  # (gridded scalar, lo/hi) of the selected sections
