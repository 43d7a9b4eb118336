"""The child process that runs Bonmin for :class:`solvers.bonmin.BonminSolver`.

Bonmin cannot be interrupted from Python and overruns its own ``bonmin.time_limit``, so the solver
runs each call here and kills this process at its deadline. Protocol: one JSON request per line
on stdin (instance, start x0, settings, model config), one JSON answer per line on the original
stdout; fd 1 itself is pointed at /dev/null (or stderr when the settings ask for logs), so no
backend output can reach the parent's stdout or corrupt the answers. EOF on stdin ends it.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any


def _serve() -> None:
    answers = os.fdopen(os.dup(1), "w")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the process
    import numpy as np

    from bookshelf_env.instance import Instance
    from solvers.bonmin import BonminSettings, BonminSolver
    from solvers.model import ModelConfig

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
