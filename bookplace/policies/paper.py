"""What the paper (Lin, Fernandez, Hong, 2024) reports in Table I, beside the registry entries.

Per policy id: the paper's method column (``label``), its note, and per training-data size its row
``(success, avg time, max time, avg objective, avg trials)``; the success is the paper's solver's
claim (KNITRO / Gurobi on an i7), not a physics check. Table I is for N = 3 only.
"""

from __future__ import annotations

TABLE_I: dict[str, dict] = {
    "constructive": dict(label="Constructive", note="gap, else all upright"),
    "mpcc_zero": dict(
        label="Zero-guess MPCC", note="zero initial guess", paper={0: ("<1%", "/", "/", "/", "/")}
    ),
    "mpcc_manual": dict(
        label="Manual-guess MPCC",
        note="one manual guess",
        paper={0: ("78.25%", "29 ms", "198 ms", "-8620", "1")},
    ),
    "mpcc_constructive": dict(
        label="Constructive-guess MPCC (ours)", note="constructive placement as the guess; Θ only"
    ),
    "admm": dict(
        label="ADMM",
        note="ADMM for MINLP, manual guess",
        paper={0: ("96.5%", "260 ms", "1.29 s", "-7250", "4.73")},
    ),
    "admm_strict": dict(label="ADMM, strict claim (ours)", note="z weight = big-M, exact rows at rounded z"),
    "bonmin": dict(label="Bonmin (B-BB)", note="exact MIBLP, manual guess"),
    "miqp_full": dict(label="Full MIQP", note="SCIP, 60 s limit, MPCC start (cold: no solution in 60 s)"),
    "knn_mpcc": dict(
        label="Data-driven MPCC",
        note="KNN top 3",
        paper={
            100: ("93.25%", "61 ms", "257 ms", "-7982", "1.27"),
            500: ("97.75%", "30 ms", "128 ms", "-8492", "1.05"),
            1000: ("99.40%", "28 ms", "110 ms", "-8506", "1.02"),
        },
    ),
    "knn_mpcc_verified": dict(label="Data-driven MPCC, verify in the loop (ours)", note="KNN top 3"),
    "knn_miqp": dict(label="Data-driven MIQP", note="KNN top 10"),  # the paper: "similar to CoCo", no numbers
    "knn_miqp_verified": dict(label="Data-driven MIQP, verify in the loop (ours)", note="KNN top 10"),
    "knn_miqp_polish": dict(
        label="Data-driven MIQP + polish (ours)", note="KNN top 10, pinned QP then exact polish"
    ),
    "bc_mpcc": dict(label="BC-warm-started MPCC (ours)", note="behaviour cloning, ensemble of 3, top 3"),
    "bc_direct": dict(
        label="BC as a direct policy (ours)", note="behaviour cloning, placement read off x, no solver"
    ),
    "coco_miqp": dict(
        label="Data-driven MIQP",
        note="CoCo top 10",
        paper={
            15000: ("94.50%", "65 ms", "190 ms", "-8637", "4.85"),
            30000: ("95.50%", "45 ms", "182 ms", "-8631", "3.85"),
            80000: ("98.75%", "16 ms", "174 ms", "-8607", "2.57"),
        },
    ),
    "coco_miqp_verified": dict(label="Data-driven MIQP, verify in the loop (ours)", note="CoCo top 10"),
    "coco_miqp_small": dict(
        label="Data-driven MIQP (ours: small CoCo)", note="CoCo, 1000 hidden units, top 10"
    ),
}

# Each Table I row of the paper (the faithful method id) and what the fidelity table shows beside it:
# the same loop with verify in it, or a stricter claim (a variant of the row), and our best route for
# the same inputs (a departure). The paper's KNN + MIQP row has no figures ("similar to CoCo").
FIDELITY_ROWS: dict[str, dict[str, tuple[str, ...]]] = {
    "mpcc_zero": {"variants": (), "departures": ("mpcc_constructive",)},
    "mpcc_manual": {"variants": (), "departures": ("mpcc_constructive",)},
    "admm": {"variants": ("admm_strict",), "departures": ("admm_finish",)},
    "knn_mpcc": {"variants": ("knn_mpcc_verified",), "departures": ("knn_exact",)},
    "knn_miqp": {"variants": ("knn_miqp_verified",), "departures": ("knn_miqp_exact",)},
    "coco_miqp": {"variants": ("coco_miqp_verified",), "departures": ("coco_miqp_exact",)},
}
