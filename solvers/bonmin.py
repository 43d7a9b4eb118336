"""The exact MIBLP given to Bonmin (casadi's bundled MINLP solver), formulation.md §3–§4.

Variables: x of :mod:`solvers.model` with the 18 mode entries z declared discrete (binary with
their [0, 1] bounds). Objective: f(x; Θ) of §4. Constraints: every family A–L with its exact
bilinear terms (r00² + r10² = 1, ||a_j|| = 1, a_jᵀv ≤ / = b_j) and the big-M mode rows; B and D
are bounds. Backend: casadi ``nlpsol(..., "bonmin")``, algorithm B-BB (NLP-based branch and bound,
IPOPT at the nodes). On this nonconvex problem B-BB is a heuristic: node NLPs are solved locally.
Built once per (N, shelf) with Θ as parameter p; started from the manual guess (or any guess
:class:`solvers.mpcc.MPCCSolver` accepts). A time-out or a failed solve is found=False.

Time limit: ``time_limit`` bounds the wall clock of the whole ``solve`` call. Bonmin overruns its
own ``bonmin.time_limit`` (seconds past it in the root's resolves and node NLPs) and cannot be
interrupted, so each solve runs in a child process (``python -m solvers.bonmin``, started on the
first call and kept) that is killed at the deadline: the call then returns found=False with status
``"wall-clock limit"``, and a fresh child starts for the next call. Bonmin's own limit is set to
``BONMIN_SHARE`` of it, so it usually stops first with its own answer. The child's fd 1 is
/dev/null: no Bonmin log reaches stdout (``print_level > 0`` sends the logs to stderr).

Bonmin options (forwarded verbatim, casadi names): ``"bonmin.algorithm"``, ``"bonmin.time_limit"``,
``"bonmin.node_limit"``, ``"bonmin.allowable_gap"``, ``"bonmin.num_resolve_at_root"``.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bookshelf_env.instance import Instance
from solvers.guesses import Guess, initial_guess_vector
from solvers.model import BookshelfModel, ModelConfig, shelf_key, worst_violation
from solvers.nlp import BuiltNLP, build_nlp
from solvers.result import SolveResult

ALGORITHMS = ("B-BB", "B-OA", "B-QG", "B-Hyb", "B-Ecp", "B-iFP")
BONMIN_SHARE = 0.7  # Bonmin's own time limit, as a share of the whole call's


@dataclass(frozen=True)
class BonminSettings:
    """Settings of :class:`BonminSolver`."""

    algorithm: str = "B-BB"  # Bonmin algorithm; B-BB is the one meant for nonconvex problems
    time_limit: float = 10.0  # s, wall-clock bound of a whole solve call (see the module docstring)
    print_level: int = 0  # 0 silences Bonmin's logs; > 0 prints them on stderr
    plugin_options: Mapping[str, Any] = field(default_factory=dict)  # forwarded verbatim
    in_process: bool = False  # run Bonmin in this process: no hard bound, logs on fd 1 (the child's mode)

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
            "bonmin.algorithm": self.algorithm, "bonmin.time_limit": BONMIN_SHARE * float(self.time_limit),
            "bonmin.bb_log_level": self.print_level, "bonmin.nlp_log_level": self.print_level,
            "bonmin.nlp_log_at_root": self.print_level,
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
        self._child: subprocess.Popen | None = None

    def __del__(self) -> None:
        self.close()

    def close(self) -> None:
        """End the Bonmin child process, if one runs (the next solve starts another)."""
        child, self._child = getattr(self, "_child", None), None
        if child is not None and child.poll() is None:
            child.kill()
            child.wait()

    def _start_child(self) -> subprocess.Popen:
        root = str(Path(__file__).resolve().parents[1])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
        return subprocess.Popen(
            [sys.executable, "-m", "solvers.bonmin"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=None if self.settings.print_level > 0 else subprocess.DEVNULL,
            cwd=root,
            env=env,
        )

    def _run_in_child(self, instance: Instance, x0: np.ndarray, deadline: float) -> dict[str, Any] | None:
        """The child's answer, or None when the deadline passed first (the child is then killed)."""
        if self._child is None or self._child.poll() is not None:
            self._child = self._start_child()
        child = self._child
        settings = {**asdict(self.settings), "plugin_options": dict(self.settings.plugin_options)}
        request = {
            "instance": instance.to_dict(),
            "theta": instance.theta.tolist(),
            "x0": x0.tolist(),
            "settings": settings,
            "model_config": asdict(self.model_config),
        }
        assert child.stdin is not None and child.stdout is not None
        try:
            child.stdin.write((json.dumps(request) + "\n").encode())
            child.stdin.flush()
            ready, _, _ = select.select([child.stdout], [], [], max(0.0, deadline - time.perf_counter()))
            line = child.stdout.readline() if ready else b""
        except OSError:
            line = b""
        if not line:
            self.close()
            self._child = self._start_child()  # warm for the next call
            return None
        return json.loads(line)

    def _build(self, instance: Instance) -> BuiltNLP:
        key = shelf_key(instance)
        if key not in self._built:
            model = BookshelfModel.for_instance(instance, self.model_config)
            lay = model.layout
            # ---- constraints A, C, E–L exact (G's Σz = 1 among them); z discrete ----
            discrete = [i >= lay.z_start for i in range(lay.n_vars)]
            opts = self.settings.casadi_options(lay.n_vars, discrete)
            self._built[key] = build_nlp(model, f"bonmin_n{model.n_books}", "bonmin", opts)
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
        if self.settings.in_process:
            try:
                out = built.solver(x0=x0, p=theta, lbx=built.lbx, ubx=built.ubx, lbg=built.lbg, ubg=built.ubg)
            except RuntimeError as e:  # the backend gave up without a result: data, not an exception
                return SolveResult(False, None, None, f"backend error: {e}", trials=trial,
                                   wall_time=time.perf_counter() - start)  # fmt: skip
            stats = built.solver.stats()
            x = np.asarray(out["x"], dtype=float).ravel()
        else:
            answer = self._run_in_child(instance, x0, start + self.settings.time_limit)
            if answer is None:
                return SolveResult(False, None, None, "wall-clock limit", trials=trial,
                                   wall_time=time.perf_counter() - start)  # fmt: skip
            if "error" in answer:
                return SolveResult(False, None, None, f"backend error: {answer['error']}", trials=trial,
                                   wall_time=time.perf_counter() - start)  # fmt: skip
            stats = answer
            x = np.asarray(answer["x"], dtype=float)
        wall = time.perf_counter() - start
        status = str(stats.get("return_status", "unknown"))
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


# ---- the child process: ``python -m solvers.bonmin`` ----
# One JSON request per line on stdin (instance, Θ, start x0, settings, model config), one JSON answer
# per line on the original stdout; fd 1 itself points at /dev/null (stderr when the settings ask for
# logs), so no backend output reaches the parent's stdout or corrupts the answers. EOF ends it.
def _serve() -> None:
    answers = os.fdopen(os.dup(1), "w")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the process
    solvers: dict[str, Any] = {}
    for line in sys.stdin:
        request = json.loads(line)
        if request["settings"].get("print_level", 0) > 0:
            os.dup2(2, 1)
        key = json.dumps([request["settings"], request["model_config"]], sort_keys=True)
        if key not in solvers:
            settings = BonminSettings(**{**request["settings"], "in_process": True})
            solvers[key] = BonminSolver(settings, ModelConfig(**request["model_config"]))
        built = solvers[key]._build(Instance.from_dict(request["instance"]))
        try:
            out = built.solver(x0=np.array(request["x0"]), p=np.array(request["theta"]), lbx=built.lbx,
                               ubx=built.ubx, lbg=built.lbg, ubg=built.ubg)  # fmt: skip
            stats = built.solver.stats()
            answer = {
                "x": [float(v) for v in np.asarray(out["x"], dtype=float).ravel()],
                "return_status": str(stats.get("return_status", "unknown")),
                "success": bool(stats.get("success", False)),
                "t_wall_total": stats.get("t_wall_total"),
                "build_time": built.build_time,
            }
        except RuntimeError as e:
            answer = {"error": str(e)}
        os.dup2(devnull, 1)
        answers.write(json.dumps(answer, allow_nan=True) + "\n")
        answers.flush()


if __name__ == "__main__":
    if sys.platform.startswith("linux"):  # die with the parent even in the middle of a solve
        import ctypes
        import signal

        try:
            ctypes.CDLL(None).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    _serve()
