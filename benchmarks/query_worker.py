"""One side of ``benchmarks/run.py query_ab``: a policy of one checkout answering test queries.

Run as ``python benchmarks/query_worker.py ROOT METHOD SIZE DATA_DIR`` with ROOT a checkout of
this repository; the caller puts ROOT first on ``PYTHONPATH``, so its packages are imported from
there. It builds the
policy (learners from ``DATA_DIR/n3_mpcc``'s first SIZE solved rows, or from evaluate.py's cache
under ``DATA_DIR/learners``), answers one warm-up query, prints ``ready``, then for every line
``i`` on stdin solves test instance i (seed ``TEST_SEED_OFFSET + i``), judges its answer with that
checkout's ``verify`` and prints one JSON line: the policy's wall time, its time split, the
verdict, the solver's claim and the placement. Only the public API of every checkout since the
``bookplace`` package is used, so an older checkout runs the same script.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main(argv: list[str]) -> None:
    root, method, size, data_dir = Path(argv[0]).resolve(), argv[1], int(argv[2]), Path(argv[3])
    import numpy as np

    import bookplace
    from bookplace import fitted_learner, make_policy, policy_spec
    from bookplace.policies.registry import learner_cache
    from bookshelf_env import TEST_SEED_OFFSET, sample_instance, verify
    from learners.dataset import load

    if root not in Path(bookplace.__file__).resolve().parents:
        raise SystemExit(
            f"query_worker: bookplace comes from {bookplace.__file__}, not {root}: "
            f"put {root} first on PYTHONPATH"
        )

    if policy_spec(method).needs_data:
        path = learner_cache(method, data_dir / "learners", 3, size)
        learner = fitted_learner(
            method,
            lambda: load(data_dir / "n3_mpcc", allow_partial=True).solved(size),
            path,
            refit_legacy=True,
        )
        policy = make_policy(method, learner=learner)
    else:
        policy = make_policy(method)

    def instance(i: int):
        return sample_instance(np.random.default_rng(TEST_SEED_OFFSET + i))

    policy.solve(instance(0))  # builds the solvers: not timed
    print("ready", flush=True)
    for line in sys.stdin:
        i = int(line)
        inst = instance(i)
        res = policy.solve(inst)
        placement = None if res.placement is None else np.asarray(res.placement).tolist()
        print(
            json.dumps(
                {
                    "i": i,
                    "wall_ms": res.wall_time * 1e3,
                    "split_ms": {k: v * 1e3 for k, v in res.extras.get("time_split", {}).items()},
                    "trials": res.trials,
                    "found": bool(res.found),
                    "fallback": bool(res.extras.get("fallback_used", False)),
                    "success": bool(placement is not None and verify(inst, res.placement).success),
                    "placement": placement,
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
