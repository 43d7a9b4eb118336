"""verify's speed: the fast path (geometry first, early stop at rest) against the full 1 s settle.

Two ways per placement, interleaved and timed in process CPU time (the machine is shared):

- full: ``verify`` with ``Tolerances(early_stop=False)`` and ``physics="always"``: vectorised
  geometry and raw stepping alone; its verdicts equal the code before the fast path exactly
  (``tests/test_fast_verify.py`` checks that against the frozen copy);
- new: ``verify`` with its defaults;
- old (``--legacy``): the frozen copy of ``verify`` before the fast path (814b22a: per-pair
  geometry, a Python frame loop) from ``tests/reference_verify.py``; it needs the repository root
  on the path (``PYTHONPATH=.``).

The placements are :func:`bookplace.evaluation.placements.placement_mix` (before-scenes,
constructive placements and perturbations that settle, slide, tip, float or overlap). Rows: CPU
ms per verify of each way, the speed-ups, how often the fast path skipped physics or stopped
early at rest, how many verdicts agree (``success`` on all; violation kinds and books on the
geometrically feasible ones) and the largest difference in final displacement.

    python benchmarks/run.py verify --n 300
    PYTHONPATH=. python benchmarks/run.py verify --n 300 --legacy
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from harness import Row, share, spread, suite

from bookplace.evaluation.placements import PLACEMENT_FAMILIES, placement_mix
from bookshelf_env import Instance, Tolerances, Verdict, verify


@dataclass(frozen=True)
class Args:
    n: int = field(default=300, metadata={"help": "placements (the families cycle over instances)"})
    seed: int = field(default=1_000_000, metadata={"help": "first instance seed (the test uses 0..39)"})
    warmup: int = field(default=20, metadata={"help": "placements verified every way before timing"})
    legacy: bool = field(
        default=False, metadata={"help": "also time the frozen pre-fast-path verify (needs PYTHONPATH=.)"}
    )

    def __post_init__(self) -> None:
        if self.n < 1 or self.warmup < 0:
            raise ValueError(f"verify needs n >= 1 and warmup >= 0, got n={self.n}, warmup={self.warmup}")


def _full(inst: Instance, placement: np.ndarray) -> Verdict:
    return verify(inst, placement, Tolerances(early_stop=False), physics="always")


def _agree(ref: Verdict, new: Verdict) -> bool:
    """Same success; on feasible placements the same violations (kind and books)."""
    if ref.success != new.success or ref.feasible != new.feasible:
        return False
    pairs = [{(v.kind, v.books) for v in verdict.violations} for verdict in (ref, new)]
    return not ref.feasible or pairs[0] == pairs[1]


def _ways(legacy: bool) -> dict[str, Callable[[Instance, np.ndarray], Verdict]]:
    ways: dict[str, Callable[[Instance, np.ndarray], Verdict]] = {"full": _full, "new": verify}
    if legacy:
        try:
            from tests.reference_verify import legacy_verify
        except ImportError as e:
            raise SystemExit(
                "verify --legacy times tests/reference_verify.py: run from the repository root with "
                f"PYTHONPATH=. ({e})"
            ) from None
        ways = {"old": legacy_verify, **ways}
    return ways


@suite("verify", Args)
def run(args: Args) -> list[Row]:
    """Interleaved CPU time per verify of each way on the placement mix, and the verdicts' agreement."""
    mix = placement_mix(args.n, args.seed)
    ways = _ways(args.legacy)
    for _, inst, p in mix[: args.warmup]:
        for way in ways.values():
            way(inst, p)
    ms: dict[str, list[float]] = {label: [] for label in ways}
    same, exact, frames, skipped, worst = 0, 0, [], 0, 0.0
    disagree: Counter[str] = Counter()
    for family, inst, p in mix:
        verdicts = {}
        for label, way in ways.items():
            t0 = time.process_time()
            verdicts[label] = way(inst, p)
            ms[label].append((time.process_time() - t0) * 1e3)
        full, new = verdicts["full"], verdicts["new"]
        if "old" in verdicts:
            exact += verdicts["old"] == full
        if _agree(full, new):
            same += 1
        else:
            disagree[family] += 1
        if new.stability is None:
            skipped += full.stability is not None
        else:
            frames.append(new.stability.frames)
            worst = max(worst, float(np.abs(new.stability.displacement - full.stability.displacement).max()))
    n = len(mix)
    rows = [Row("placements", n, "", {"families": ",".join(PLACEMENT_FAMILIES), "seed": args.seed})]
    for label, t in ms.items():
        rows += spread(t, "ms", way=label, clock="process CPU")
    new_ms = np.array(ms["new"])
    for label in [w for w in ways if w != "new"]:
        base = np.array(ms[label])
        rows += [
            Row("speedup_median", float(np.median(base) / np.median(new_ms)), "x", {"over": label}),
            Row(
                "speedup_p90",
                float(np.percentile(base, 90) / np.percentile(new_ms, 90)),
                "x",
                {"over": label},
            ),
            Row("speedup_total", float(base.sum() / new_ms.sum()), "x", {"over": label}),
        ]
    n_frames = int(round(Tolerances().settle_time / Tolerances().physics.frame_dt))
    early = int(np.sum(np.array(frames) < n_frames))
    rows += [
        share("physics_skipped", skipped, n, why="geometry failed"),
        share("stopped_early", early, len(frames), of_what="simulated placements"),
        Row(
            "median_frames", float(np.median(frames)) if frames else None, "frames", {"full_settle": n_frames}
        ),
        share("agree", same, n, ways="new vs full"),
        Row("max_displacement_diff", worst, "px", {"ways": "new vs full", "where": "both simulated"}),
    ]
    rows += [Row("disagree", k, "", {"family": f}) for f, k in sorted(disagree.items())]
    if "old" in ways:
        rows.append(share("identical", exact, n, ways="full vs old", what="whole verdict"))
    return rows
