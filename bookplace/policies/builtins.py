"""The built-in registry entries, in the paper's Table I order, with the paper's figures
(:mod:`bookplace.policies.paper`); :mod:`bookplace.policies.registry` reads :data:`BUILTINS` the first
time it is asked for a name (this module imports no registry)."""

from __future__ import annotations

from typing import Any

from bookplace.policies.paper import TABLE_I

_HERE = "bookplace.policies.pipelines"


def _entry(name: str, factory: str, description: str, **fields: Any) -> dict[str, Any]:
    learner = fields.pop("learner", None)
    return dict(
        name=name,
        factory=factory if ":" in factory else f"{_HERE}:{factory}",
        description=description,
        learner=None if learner is None else f"{_HERE}:{learner}",
        needs_data=learner is not None,
        **fields,
    )


# the registry reads these (with the paper's figures) the first time it is asked for a name
BUILTINS: list[dict[str, Any]] = [
    _entry("constructive", "constructive",
           "rule-based baseline: the in-hand book upright in the widest gap, else all upright",
           solver="rule"),
    _entry("mpcc_zero", "mpcc_zero", "MPCC (casadi + IPOPT) from the all-zero guess, the paper's",
           solver="IPOPT"),
    _entry("mpcc_manual", "mpcc_manual", "MPCC from the before-scene, the paper's manual guess",
           solver="IPOPT", needs_before_scene=True),
    _entry("mpcc_constructive", "mpcc_constructive",
           "MPCC from the constructive placement (ours; Θ only): Uno, then capped IPOPT if verify rejects",
           solver="Uno+IPOPT"),
    _entry("admm", "admm", "ADMM between a SCIP MIQP block and an IPOPT NLP block, manual guess",
           solver="SCIP+IPOPT", needs_before_scene=True),
    _entry("admm_strict", "admm_strict",
           "ADMM with the strict claim: z weighted by the big-M, exact rows at rounded z within 1e-3 (ours)",
           solver="SCIP+IPOPT", needs_before_scene=True),
    _entry("admm_finish", "admm_finish",
           "ADMM, then its NLP block with the modes fixed when the loop stops unconverged (ours)",
           solver="SCIP+IPOPT", needs_before_scene=True),
    # its module builds on this one's factories, so the entry names it by path (no import circle)
    _entry("best_of_starts", "bookplace.policies.best_of:best_of_starts",
           "every label start (manual MPCC, constructive MPCC, exact re-solve), the cheapest verified (ours)",
           solver="IPOPT+Uno+PIQP", needs_before_scene=True),
    _entry("bonmin", "bonmin", "the exact MIBLP in casadi's Bonmin (B-BB), manual guess",
           solver="Bonmin", needs_before_scene=True),
    _entry("miqp_full", "miqp_full", "the piecewise-McCormick MIQP solved whole by SCIP (60 s, MPCC start)",
           solver="SCIP", needs_before_scene=True),
    _entry("knn_mpcc", "learner_mpcc",
           "KNN in scaled Θ, the neighbours' solutions as MPCC warm starts, top 3, first solver success",
           learner="knn_learner_x", solver="IPOPT"),
    _entry("knn_mpcc_verified", "learner_mpcc_verified",
           "knn_mpcc with verify in the loop: the first neighbour whose point verify accepts (ours)",
           learner="knn_learner_x", solver="IPOPT"),
    _entry("knn_mpcc_fast", "knn_mpcc_fast",
           "KNN's top 3 stored x + multipliers as primal-dual starts; Uno on them, then capped IPOPT, ours",
           learner="knn_learner_duals", solver="Uno+IPOPT"),
    _entry("knn_miqp", "miqp_from_learner",
           "KNN, the neighbours' 130-bit vectors into the pinned QP, top 10, first QP-feasible",
           learner="knn_learner_binaries", solver="pinned QP"),
    _entry("knn_miqp_verified", "miqp_from_learner_verified",
           "knn_miqp with verify in the loop: the first QP point verify accepts (ours)",
           learner="knn_learner_binaries", solver="pinned QP"),
    _entry("knn_miqp_polish", "knn_miqp_polish", "knn_miqp, then an exact IPOPT polish, modes fixed (ours)",
           learner="knn_learner_binaries", solver="PIQP+IPOPT"),
    _entry("bc_mpcc", "learner_mpcc_verified",
           "behaviour cloning (3-member ensemble) as MPCC warm starts, top 3 (ours)",
           learner="bc_learner", solver="IPOPT", cache="bc"),
    _entry("bc_direct", "bc_direct", "behaviour cloning's regressed poses as the placement, no solver (ours)",
           learner="bc_learner", solver="none", cache="bc"),
    _entry("coco_miqp", "miqp_from_learner",
           "CoCo classifier (the paper's 10 000 units), top 10, pinned QP, first QP-feasible",
           learner="coco_learner", solver="pinned QP", cache="coco"),
    _entry("coco_miqp_verified", "miqp_from_learner_verified",
           "coco_miqp with verify in the loop: the first QP point verify accepts (ours)",
           learner="coco_learner", solver="pinned QP", cache="coco"),
    _entry("coco_miqp_small", "miqp_from_learner", "CoCo with 1000 hidden units, top 10, pinned QP (ours)",
           learner="coco_small_learner", solver="pinned QP", cache="coco_small"),
    _entry("knn_exact", "knn_exact",
           "KNN's top 20 stored solutions re-solved exactly, cheapest of first 3 verified, fallback (ours)",
           learner="knn_learner_x", solver="PIQP"),
    _entry("knn_exact_cheapest", "knn_exact_cheapest",
           "knn_exact with all 20 re-solves ranked: the cheapest verified neighbour (ours)",
           learner="knn_learner_x", solver="PIQP"),
    _entry("knn_exact_diverse", "knn_exact_diverse",
           "knn_exact, then the nearest neighbour of each mode pattern its 20 lack (20 more) before "
           "the fallback (ours)",
           learner="knn_learner_x", solver="PIQP"),
    _entry("knn_exact_diverse_ranked", "knn_exact_diverse_ranked",
           "knn_exact_diverse with its first 12 re-solves verified cheapest first (ours; for shifted "
           "shelves)",
           learner="knn_learner_x", solver="PIQP"),
    _entry("knn_miqp_exact", "miqp_exact",
           "KNN's top 20 bit vectors → pinned QP (cells free) → exact re-solve → verify → fallback (ours)",
           learner="knn_learner_binaries", solver="PIQP"),
    _entry("coco_miqp_exact", "coco_miqp_exact",
           "CoCo over modes (1000 units), each class's nearest row: the first 6 rows' stored x re-solved "
           "exactly, cheapest first, then each row's bits → pinned QP → exact re-solve, fallback (ours)",
           learner="coco_exact_learner", solver="PIQP", cache="coco_exact_modes"),
    _entry("miqp_full_exact", "miqp_full_exact", "miqp_full, then the exact re-solve from its point (ours)",
           solver="SCIP+PIQP", needs_before_scene=True),
]  # fmt: skip

BUILTINS = [{**entry, **TABLE_I.get(entry["name"], {})} for entry in BUILTINS]
