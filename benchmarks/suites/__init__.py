"""The suites of the benchmark harness, one module each; importing this package registers them all.

World: verify, generator, env, env_throughput, tolerances, ties. Solvers: mpcc, mpcc_strategies, admm,
admm_sweep, miqp, pinned_qp, exact, best_known. Learners: learner_speed, coco_step, coco_scale,
coco_levers, labels. Policies: route, query_ab (one policy in two checkouts, interleaved),
model_timing, model_profiles, evaluate (a whole evaluate.py sweep), ray_sweep (that sweep on Ray),
n_sweep (N = 3 … 8), shift (every method on each named test distribution).
"""

from suites import (  # noqa: F401
    admm,
    admm_sweep,
    best_known,
    coco_levers,
    coco_scale,
    coco_step,
    env,
    env_throughput,
    evaluate,
    exact,
    generator,
    labels,
    learner_speed,
    miqp,
    model_profiles,
    model_timing,
    mpcc,
    mpcc_strategies,
    n_sweep,
    pinned_qp,
    query_ab,
    ray_sweep,
    route,
    shift,
    ties,
    tolerances,
    verify,
)
