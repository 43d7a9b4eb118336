"""MPCC reformulation of the book placement MIBLP, solved as one NLP (formulation.md §6).

Variables: x of :mod:`solvers.model` (poses, rotations, vertices, separating lines) with the
mode binaries relaxed to z ∈ [0, 1]. Objective: f(x; Θ) of §4. Constraints: every family A–L
with its exact bilinear terms (r00² + r10² = 1, ||a_j|| = 1, a_jᵀv ≤ / = b_j), Σ z = 1 per book,
the big-M mode rows, and the complementarity z (1 − z) ≤ ε (ε = 1e-8) that pushes z to {0, 1}.
B and D are variable bounds. Backend: casadi ``nlpsol``, IPOPT with MUMPS by default (the paper
used KNITRO); any casadi NLP plugin can be named, ``"uno"`` with quiet filtersqp defaults (3–4×
faster per solve here, verifies less often: chaining it with IPOPT is the composition layer's
job, ``bookplace.policies.mpcc_strategies.MPCC_STRATEGIES``). The NLP is built once per (N, shelf) with Θ as
its parameter p, then re-solved for each instance from a new initial guess (zero, manual, a
placement, a stored x, a previous SolveResult, or a mapping ``{"x", "lam_x", "lam_g"}`` such as a
stored dataset row). A SolveResult (or such a mapping) carries multipliers: with
IPOPT it is solved by a second NLP built with ``warm_start_options`` (primal-dual warm start,
small μ0), which from an instance's own optimum converges in a few iterations.

Common plugin options (forwarded verbatim, casadi names): ``"ipopt.tol"``,
``"ipopt.acceptable_tol"``, ``"ipopt.mu_init"``, ``"ipopt.linear_solver"``,
``"ipopt.warm_start_init_point"``; for ``"sqpmethod"``: ``"qpsol"``, ``"hessian_approximation"``.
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
from solvers.model import BookshelfModel, ModelConfig, shelf_key, worst_violation
from solvers.nlp import BuiltNLP, build_nlp
from solvers.result import SolveResult

WARM_START_IPOPT = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-6,
    "ipopt.warm_start_bound_push": 1e-9,
    "ipopt.warm_start_slack_bound_push": 1e-9,
    "ipopt.warm_start_mult_bound_push": 1e-9,
}


@dataclass(frozen=True)
class MPCCSettings:
    """Settings of :class:`MPCCSolver`."""

    plugin: str = "ipopt"  # casadi nlpsol plugin ("ipopt", "uno", "sqpmethod", ...)
    max_iter: int = 1000  # backend iteration cap
    time_limit: float = 10.0  # s, wall clock per solve (IPOPT max_wall_time; ignored by others)
    complementarity_eps: float = 1e-8  # ε in z (1 − z) ≤ ε
    print_level: int = 0  # IPOPT print level; 0 silences the backend
    plugin_options: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim
    # IPOPT only: used (on top of plugin_options) when the guess is a SolveResult with multipliers: a
    # primal-dual warm start. With cold IPOPT defaults (μ0 = 0.1, bound push 1e-2) a start at the
    # optimum is pushed off the active complementarity rows and takes as long as a cold start.
    warm_start_options: Mapping[str, Any] = field(default_factory=lambda: dict(WARM_START_IPOPT))

    def __post_init__(self) -> None:
        if not isinstance(self.plugin, str) or not ca.has_nlpsol(self.plugin):
            raise ValueError(
                f"MPCCSettings.plugin {self.plugin!r} is not an available casadi nlpsol plugin "
                "(e.g. 'ipopt', 'sqpmethod')"
            )
        if not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"MPCCSettings.max_iter must be an int >= 1, got {self.max_iter!r}")
        if not np.isfinite(self.time_limit) or self.time_limit <= 0:
            raise ValueError(f"MPCCSettings.time_limit must be positive seconds, got {self.time_limit!r}")
        if not 0 <= self.complementarity_eps < 0.25:
            raise ValueError(
                f"MPCCSettings.complementarity_eps must be in [0, 0.25), got {self.complementarity_eps!r}"
            )
        if not isinstance(self.print_level, int) or not 0 <= self.print_level <= 12:
            raise ValueError(f"MPCCSettings.print_level must be an int in [0, 12], got {self.print_level!r}")
        if not isinstance(self.plugin_options, Mapping) or not isinstance(self.warm_start_options, Mapping):
            raise ValueError(
                "MPCCSettings.plugin_options and warm_start_options must be mappings, got "
                f"{type(self.plugin_options)} and {type(self.warm_start_options)}"
            )

    def casadi_options(self, warm: bool = False) -> dict[str, Any]:
        """The nlpsol options: quiet defaults for the plugin, ``plugin_options`` on top, then
        ``warm_start_options`` when ``warm``."""
        opts: dict[str, Any] = {"print_time": False, "record_time": True, "error_on_fail": False}
        if self.plugin == "ipopt":
            opts.update({
                "ipopt.print_level": self.print_level,
                "ipopt.sb": "yes",  # no banner
                "ipopt.max_iter": self.max_iter,
                "ipopt.max_wall_time": float(self.time_limit),
                "ipopt.linear_solver": "mumps",
            })  # fmt: skip
        elif self.plugin == "uno":
            opts.update({
                "uno.preset": "filtersqp",  # Uno's trust-region filter SQP (the measurements)
                "uno.logger": "SILENT" if self.print_level == 0 else "INFO",
                "uno.print_solution": "no",
                "uno.max_iterations": self.max_iter,
                "uno.time_limit": float(self.time_limit),
            })  # fmt: skip
        elif self.plugin == "sqpmethod":
            opts.update({
                "max_iter": self.max_iter,
                "print_header": False,
                "print_iteration": self.print_level > 0,
                "print_status": self.print_level > 0,
                "qpsol": "qrqp",
                "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
            })  # fmt: skip
        opts.update(dict(self.plugin_options))
        if warm:
            opts.update(dict(self.warm_start_options))
        return opts


class MPCCSolver:
    """The MPCC of §6 as a re-solvable casadi NLP; ``solve(instance, guess) -> SolveResult``."""

    def __init__(self, settings: MPCCSettings | None = None, model_config: ModelConfig | None = None) -> None:
        self.settings = settings or MPCCSettings()
        self.model_config = model_config or ModelConfig()
        self._built: dict[tuple[int, float, float, bool], BuiltNLP] = {}

    def model_for(self, instance: Instance) -> BookshelfModel:
        """The MIBLP this solver uses for the instance's N and shelf."""
        return self._build(instance).model

    def _build(self, instance: Instance, warm: bool = False) -> BuiltNLP:
        key = (*shelf_key(instance), warm)
        if key not in self._built:
            self._built[key] = self._build_nlp(BookshelfModel.for_instance(instance, self.model_config), warm)
        return self._built[key]

    def _build_nlp(self, model: BookshelfModel, warm: bool) -> BuiltNLP:
        lay, eps = model.layout, self.settings.complementarity_eps

        # ---- complementarity: z (1 − z) ≤ ε drives each relaxed binary to 0 or 1 ----
        def complementarity(x: Any) -> list[tuple[Any, float, float]]:
            return [(x[i] * (1 - x[i]), -np.inf, eps) for i in range(lay.z_start, lay.n_vars)]

        options = self.settings.casadi_options(warm)
        return build_nlp(model, f"mpcc_n{model.n_books}", self.settings.plugin, options, complementarity)

    def solve(
        self, instance: Instance, guess: Guess | Mapping[str, Any] = "manual", trial: int = 1
    ) -> SolveResult:
        """Solve the MPCC for ``instance`` from ``guess``; a failed solve has found=False.

        ``guess`` is anything :func:`solvers.guesses.initial_guess_vector` takes, or a mapping with
        ``x`` and the multipliers ``lam_x``, ``lam_g`` of this NLP (e.g. a stored dataset row): like a
        SolveResult with multipliers, that is a primal-dual start (IPOPT: the warm-start NLP).

        Raises:
            ValueError: misuse only: an unknown guess name, bad shapes, NaN, a manual guess
                without a before-scene.
        """
        multipliers = _multipliers(guess)
        has_multipliers = multipliers is not None
        if isinstance(guess, Mapping):
            guess = guess["x"]
        warm = has_multipliers and self.settings.plugin == "ipopt" and bool(self.settings.warm_start_options)
        built = self._build(instance, warm)  # once per (N, shelf); its time is in extras["build_time"]
        start = time.perf_counter()
        model = built.model
        theta = instance.theta
        if not np.all(np.isfinite(theta)):
            raise ValueError(f"instance Θ contains NaN or inf: {theta}")
        x0 = np.clip(initial_guess_vector(model, instance, guess), built.lbx, built.ubx)
        args: dict[str, Any] = dict(
            x0=x0, p=theta, lbx=built.lbx, ubx=built.ubx, lbg=built.lbg, ubg=built.ubg
        )
        if has_multipliers:
            lam_x, lam_g = multipliers
            if len(lam_g) != len(built.lbg) or len(lam_x) != len(built.lbx):
                raise ValueError("the guess's multipliers belong to a differently built NLP")
            args.update(lam_x0=lam_x, lam_g0=lam_g)
        try:
            out = built.solver(**args)
        except RuntimeError as e:  # the backend gave up without a result: data, not an exception
            return SolveResult(False, None, None, f"backend error: {e}", trials=trial,
                               wall_time=time.perf_counter() - start)  # fmt: skip
        stats = built.solver.stats()
        x = np.asarray(out["x"], dtype=float).ravel()
        found = bool(stats.get("success", False)) and bool(np.all(np.isfinite(x)))
        if np.all(np.isfinite(x)):
            violations = model.residuals(x, theta)  # = model.max_violation, from a built function
            worst = worst_violation(violations)
            placement, binaries = model.placement(x), model.binaries(x)
            objective = float(model.objective(x, theta))
        else:
            violations, worst, placement, binaries, objective = {}, None, None, None, None
        return SolveResult(
            found=found,
            placement=placement if found else None,
            objective=objective if found else None,
            status=str(stats.get("return_status", "unknown")),
            trials=trial,
            wall_time=time.perf_counter() - start,
            solver_time=float(stats.get("t_wall_total", np.nan)),
            binaries=binaries,
            x=x,
            max_violation=worst,
            violations=violations,
            iterations=int(stats["iter_count"]) if "iter_count" in stats else None,
            extras={
                "build_time": built.build_time,
                "backend": self.settings.plugin,
                "lam_x": np.asarray(out["lam_x"], dtype=float).ravel(),
                "lam_g": np.asarray(out["lam_g"], dtype=float).ravel(),
                "last_placement": placement,
            },
        )


def _multipliers(guess: Guess | Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """(lam_x, lam_g) a guess carries: a SolveResult's extras, or a mapping with x, lam_x, lam_g."""
    source: Any = None
    if isinstance(guess, SolveResult):
        source = guess.extras
    elif isinstance(guess, Mapping):
        if "x" not in guess:
            raise ValueError(
                f"a mapping used as a guess needs 'x' (and optionally lam_x, lam_g), got {list(guess)}"
            )
        source = guess
    if source is None or "lam_x" not in source or "lam_g" not in source:
        return None
    lam_x = np.asarray(source["lam_x"], dtype=float).ravel()
    lam_g = np.asarray(source["lam_g"], dtype=float).ravel()
    if not (np.all(np.isfinite(lam_x)) and np.all(np.isfinite(lam_g))):
        return None  # a row stored without multipliers (NaN): a primal start only
    return lam_x, lam_g
