"""The exact MIBLP given to Bonmin (casadi's bundled MINLP solver), formulation.md §3–§4.

Variables: x of :mod:`solvers.model` with the 18 mode entries z declared discrete (binary with
their [0, 1] bounds). Objective: f(x; Θ) of §4. Constraints: every family A–L with its exact
bilinear terms (r00² + r10² = 1, ||a_j|| = 1, a_jᵀv ≤ / = b_j) and the big-M mode rows; B and D
are bounds. Backend: casadi ``nlpsol(..., "bonmin")``, algorithm B-BB (NLP-based branch and bound,
IPOPT at the nodes). On this nonconvex problem B-BB is a heuristic: node NLPs are solved locally.
Built once per (N, shelf) with Θ as parameter p; started from the manual guess (or any guess
:class:`solvers.mpcc.MPCCSolver` accepts). A time-out or a failed solve is found=False.

Bonmin options (forwarded verbatim, casadi names): ``"bonmin.algorithm"``, ``"bonmin.time_limit"``,
``"bonmin.node_limit"``, ``"bonmin.allowable_gap"``, ``"bonmin.num_resolve_at_root"``.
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
from solvers.model import FAMILIES, BookshelfModel, ModelConfig, shelf_key, worst_violation
from solvers.mpcc import BuiltNLP
from solvers.result import SolveResult

ALGORITHMS = ("B-BB", "B-OA", "B-QG", "B-Hyb", "B-Ecp", "B-iFP")


@dataclass(frozen=True)
class BonminSettings:
    """Settings of :class:`BonminSolver`."""

    algorithm: str = "B-BB"  # Bonmin algorithm; B-BB is the one meant for nonconvex problems
    time_limit: float = 10.0  # s, Bonmin's wall-clock limit per solve
    print_level: int = 0  # 0 silences Bonmin's B&B and node-NLP logs
    plugin_options: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"BonminSettings.algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if (
            isinstance(self.time_limit, bool)
            or not isinstance(self.time_limit, int | float)
            or not np.isfinite(self.time_limit)
            or self.time_limit <= 0
        ):
            raise ValueError(f"BonminSettings.time_limit must be positive seconds, got {self.time_limit!r}")
        if (
            isinstance(self.print_level, bool)
            or not isinstance(self.print_level, int)
            or self.print_level < 0
        ):
            raise ValueError(f"BonminSettings.print_level must be an int >= 0, got {self.print_level!r}")
        if not isinstance(self.plugin_options, Mapping):
            raise ValueError(
                f"BonminSettings.plugin_options must be a mapping, got {type(self.plugin_options)}"
            )

    def casadi_options(self, n_vars: int, discrete: list[bool]) -> dict[str, Any]:
        opts: dict[str, Any] = {
            "print_time": False, "record_time": True, "error_on_fail": False, "discrete": discrete,
            "bonmin.algorithm": self.algorithm, "bonmin.time_limit": float(self.time_limit),
            "bonmin.bb_log_level": self.print_level, "bonmin.nlp_log_level": self.print_level,
            "bonmin.print_level": self.print_level, "bonmin.sb": "yes",
        }  # fmt: skip
        opts.update(dict(self.plugin_options))
        return opts


class BonminSolver:
    """The exact MIBLP in Bonmin; ``solve(instance, guess) -> SolveResult``."""

    def __init__(
        self, settings: BonminSettings | None = None, model_config: ModelConfig | None = None
    ) -> None:
        self.settings = settings or BonminSettings()
        self.model_config = model_config or ModelConfig()
        self._built: dict[tuple[int, float, float], BuiltNLP] = {}

    def _build(self, instance: Instance) -> BuiltNLP:
        key = shelf_key(instance)
        if key not in self._built:
            start = time.perf_counter()
            model = BookshelfModel.for_instance(instance, self.model_config)
            lay = model.layout
            x = ca.SX.sym("x", lay.n_vars)
            p = ca.SX.sym("theta", model.theta_size)
            # ---- constraints A, C, E–L exact; G's Σz = 1; B and D are bounds ----
            rows = model.rows(x, p, [f for f in FAMILIES if f not in ("B", "D")])
            nlp = {"x": x, "p": p, "f": model.objective(x, p), "g": ca.vertcat(*[r.expr for r in rows])}
            discrete = [i >= lay.z_start for i in range(lay.n_vars)]
            opts = self.settings.casadi_options(lay.n_vars, discrete)
            try:
                solver = ca.nlpsol(f"bonmin_n{model.n_books}", "bonmin", nlp, opts)
            except RuntimeError as e:
                raise ValueError(f"casadi rejected the Bonmin options {opts}: {e}") from e
            lbx, ubx = model.bounds()
            lbg, ubg = np.array([r.lb for r in rows]), np.array([r.ub for r in rows])
            self._built[key] = BuiltNLP(model, solver, lbx, ubx, lbg, ubg, time.perf_counter() - start)
        return self._built[key]

    def model_for(self, instance: Instance) -> BookshelfModel:
        """The MIBLP this solver uses for the instance's N and shelf."""
        return self._build(instance).model

    def solve(self, instance: Instance, guess: Guess = "manual", trial: int = 1) -> SolveResult:
        """Solve the MIBLP from ``guess``; a failed or timed-out solve has found=False.

        Raises:
            ValueError: misuse only: an unknown guess, bad shapes, NaN, a manual guess without a
                before-scene.
        """
        built = self._build(instance)
        start = time.perf_counter()
        model, theta = built.model, instance.theta
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"instance Θ contains NaN or inf: {theta}")
        x0 = np.clip(initial_guess_vector(model, instance, guess), built.lbx, built.ubx)
        lay = model.layout
        x0[lay.z_slice] = np.rint(x0[lay.z_slice])
        try:
            out = built.solver(x0=x0, p=theta, lbx=built.lbx, ubx=built.ubx, lbg=built.lbg, ubg=built.ubg)
        except RuntimeError as e:  # the backend gave up without a result: data, not an exception
            return SolveResult(False, None, None, f"backend error: {e}", trials=trial,
                               wall_time=time.perf_counter() - start)  # fmt: skip
        wall = time.perf_counter() - start
        stats = built.solver.stats()
        status = str(stats.get("return_status", "unknown"))
        x = np.asarray(out["x"], dtype=float).ravel()
        finite = bool(np.all(np.isfinite(x)))
        found = bool(stats.get("success", False)) and finite
        if finite:
            x = np.clip(x, built.lbx, built.ubx)
            violations = model.max_violation(x, theta)
            worst = worst_violation(violations)
            placement, binaries, objective = (
                model.placement(x),
                model.binaries(x),
                float(model.objective(x, theta)),
            )
        else:
            violations, worst, placement, binaries, objective = {}, None, None, None, None
        solver_time = stats.get("t_wall_total")
        return SolveResult(
            found=found,
            placement=placement if found else None,
            objective=objective if found else None,
            status=status,
            trials=trial,
            wall_time=wall,
            solver_time=float(solver_time) if solver_time is not None else wall,
            binaries=binaries,
            x=x if finite else None,
            max_violation=worst,
            violations=violations,
            extras={"build_time": built.build_time, "last_placement": placement},
        )
