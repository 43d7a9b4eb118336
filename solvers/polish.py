"""Exact-feasibility polish of an approximate solution with the modes fixed (formulation.md §10.4).

The pinned QP's point satisfies the chord / McCormick approximation, so books may overlap by
several px and shrink by up to 3 %. The polish solves the exact MIBLP with z fixed to the given
modes, i.e. a smooth NLP: min f(x; Θ) s.t. the exact rows A, C, E–L (z constant), B and D as
bounds, started from the approximate point. Backend: casadi ``nlpsol`` with IPOPT (MUMPS),
built once per (N, shelf) with Θ and z as parameters of the bounds, re-solved per call.

IPOPT options (forwarded verbatim): ``"ipopt.tol"``, ``"ipopt.max_iter"``, ``"ipopt.mu_init"``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from bookshelf_env.instance import Instance
from solvers.model import FAMILIES, BookshelfModel, ModelConfig, shelf_key, worst_violation
from solvers.result import SolveResult


@dataclass(frozen=True)
class PolishSettings:
    """Settings of :class:`ExactPolisher`."""

    max_iter: int = 200  # IPOPT iterations
    time_limit: float = 5.0  # s, IPOPT max_wall_time
    plugin_options: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim

    def __post_init__(self) -> None:
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"PolishSettings.max_iter must be an int >= 1, got {self.max_iter!r}")
        if not np.isfinite(self.time_limit) or self.time_limit <= 0:
            raise ValueError(f"PolishSettings.time_limit must be positive seconds, got {self.time_limit!r}")
        if not isinstance(self.plugin_options, Mapping):
            raise ValueError(f"PolishSettings.plugin_options must be a mapping, got {self.plugin_options!r}")


class ExactPolisher:
    """``polish(instance, x) -> SolveResult``: the exact NLP with x's modes fixed, from x."""

    def __init__(
        self, settings: PolishSettings | None = None, model_config: ModelConfig | None = None
    ) -> None:
        self.settings = settings or PolishSettings()
        self.model_config = model_config or ModelConfig()
        self._built: dict[tuple, tuple] = {}

    def _build(self, instance: Instance) -> tuple:
        key = shelf_key(instance)
        if key not in self._built:
            model = BookshelfModel.for_instance(instance, self.model_config)
            x = ca.SX.sym("x", model.layout.n_vars)
            p = ca.SX.sym("theta", model.theta_size)
            # ---- exact rows with z as (bound-fixed) variables; G holds trivially for one-hot z ----
            rows = model.rows(x, p, [f for f in FAMILIES if f not in ("B", "D", "G")])
            opts = {
                "print_time": False,
                "error_on_fail": False,
                "ipopt.print_level": 0,
                "ipopt.sb": "yes",
                "ipopt.max_iter": self.settings.max_iter,
                "ipopt.max_wall_time": float(self.settings.time_limit),
                "ipopt.linear_solver": "mumps",
            }
            opts.update(dict(self.settings.plugin_options))
            nlp = {"x": x, "p": p, "f": model.objective(x, p), "g": ca.vertcat(*[r.expr for r in rows])}
            solver = ca.nlpsol(f"polish_n{key[0]}", "ipopt", nlp, opts)
            lbg = np.array([r.lb for r in rows])
            ubg = np.array([r.ub for r in rows])
            self._built[key] = (model, solver, lbg, ubg)
        return self._built[key]

    def solve(self, instance: Instance, guess: np.ndarray, trial: int = 1) -> SolveResult:
        """The solver protocol: ``guess`` is the model vector x to polish."""
        return self.polish(instance, guess, trial=trial)

    def polish(self, instance: Instance, x: np.ndarray, trial: int = 1) -> SolveResult:
        """Polish the model vector ``x`` (z in x are the fixed modes)."""
        start = time.perf_counter()
        model, solver, lbg, ubg = self._build(instance)
        lay = model.layout
        x = np.asarray(x, dtype=float)
        if x.shape != (lay.n_vars,):
            raise ValueError(f"x must have shape ({lay.n_vars},), got {x.shape}")
        lbx, ubx = model.bounds()
        z = np.rint(np.clip(x[lay.z_slice], 0, 1))
        lbx[lay.z_slice] = ubx[lay.z_slice] = z
        x0 = np.clip(x, lbx, ubx)
        out = solver(x0=x0, p=instance.theta, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        xs = np.asarray(out["x"], dtype=float).ravel()
        found = bool(stats.get("success", False)) and bool(np.all(np.isfinite(xs)))
        violations = model.max_violation(xs, instance.theta) if np.all(np.isfinite(xs)) else {}
        worst = worst_violation(violations)
        return SolveResult(
            found=found,
            placement=model.placement(xs) if found else None,
            objective=float(model.objective(xs, instance.theta)) if found else None,
            status=str(stats.get("return_status", "unknown")),
            trials=trial,
            wall_time=time.perf_counter() - start,
            solver_time=float(stats.get("t_wall_total", np.nan)),
            binaries=model.binaries(xs),
            x=xs,
            max_violation=worst,
            violations=violations,
            iterations=int(stats["iter_count"]) if "iter_count" in stats else None,
        )
