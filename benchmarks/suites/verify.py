"""verify's speed: the fast path (geometry first, early stop at rest) against the full 1 s settle,
and (``--before``) today's verify against the code before issue 29.

The ways per placement, interleaved (their order alternating) and timed in process CPU time (the
machine is shared):

- full: ``verify`` with ``Tolerances(early_stop=False)`` and ``physics="always"``: vectorised
  geometry and raw stepping alone; its verdicts equal the code before the fast path exactly
  (``tests/test_fast_verify.py`` checks that against the frozen copy);
- new: ``verify`` with its defaults;
- before (``--before``): ``verify`` at bc168af, before issue 29 (its world built through pymunk's
  Python API), from ``tests/reference_verify.py``: same rules, so every verdict must be identical
  to new's bit for bit (success, feasible, stable, each violation's kind, books and amount, the
  stability report and its frames, objective and cost);
- old (``--legacy``): the frozen copy of ``verify`` before the fast path (814b22a: per-pair
  geometry, a Python frame loop) from ``tests/reference_verify.py``.

``--before`` and ``--legacy`` need the repository root on the path (``PYTHONPATH=.``).

The placements are :func:`bookplace.evaluation.placements.placement_mix` (before-scenes,
constructive placements and perturbations that settle, slide, tip, float or overlap), ``--n`` at
the first of ``--n-books`` and ``--n-more`` at each further N. Rows, per N: CPU ms per verify of
each way, the speed-ups, how often the fast path skipped physics or stopped early at rest, how
many verdicts agree (``success`` on all; violation kinds and books on the geometrically feasible
ones), the largest difference in final displacement, and with ``--before`` how many verdicts
differ from before's at all. ``--profile`` adds where a call's time goes (mean CPU ms per call:
geometry, world build with its input checks and teardown, stepping, the rest) for new and, with
``--before``, before, each part timed again alone on the same placements.

    python benchmarks/run.py verify --n 300
    PYTHONPATH=. python benchmarks/run.py verify --n 300 --legacy
    PYTHONPATH=. python benchmarks/run.py verify --n 2000 --before --profile --n-books 3 2 5 --n-more 500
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
from bookshelf_env import physics as _physics
from bookshelf_env.physics import PhysicsConfig
from bookshelf_env.verify import _geometry_violations

Way = Callable[[Instance, np.ndarray], Verdict]


@dataclass(frozen=True)
class Args:
    n: int = field(
        default=300, metadata={"help": "placements at the first N (the families cycle over instances)"}
    )
    seed: int = field(default=1_000_000, metadata={"help": "first instance seed (the test uses 0..39)"})
    warmup: int = field(default=20, metadata={"help": "placements verified every way before timing"})
    legacy: bool = field(
        default=False, metadata={"help": "also time the frozen pre-fast-path verify (needs PYTHONPATH=.)"}
    )
    before: bool = field(
        default=False, metadata={"help": "also time verify before issue 29 (bc168af; needs PYTHONPATH=.)"}
    )
    n_books: tuple[int, ...] = field(default=(3,), metadata={"help": "N of the instances, first one first"})
    n_more: int = field(default=300, metadata={"help": "placements at each N after the first"})
    profile: bool = field(default=False, metadata={"help": "also time each part of a call alone"})

    def __post_init__(self) -> None:
        if self.n < 1 or self.warmup < 0 or self.n_more < 1:
            raise ValueError(
                f"verify needs n >= 1, n_more >= 1 and warmup >= 0, got n={self.n}, "
                f"n_more={self.n_more}, warmup={self.warmup}"
            )
        if (
            not self.n_books
            or not all(1 <= k <= 8 for k in self.n_books)
            or len(set(self.n_books)) < len(self.n_books)
        ):
            raise ValueError(f"verify needs distinct n_books in 1..8, got {self.n_books}")


def _full(inst: Instance, placement: np.ndarray) -> Verdict:
    return verify(inst, placement, Tolerances(early_stop=False), physics="always")


def _agree(ref: Verdict, new: Verdict) -> bool:
    """Same success; on feasible placements the same violations (kind and books)."""
    if ref.success != new.success or ref.feasible != new.feasible:
        return False
    pairs = [{(v.kind, v.books) for v in verdict.violations} for verdict in (ref, new)]
    return not ref.feasible or pairs[0] == pairs[1]


def identical(a: Verdict, b: Verdict) -> bool:
    """The whole verdict, bit for bit: every field (the stability report's arrays exactly) and the
    frames the stability test ran."""
    frames = [None if v.stability is None else v.stability.frames for v in (a, b)]
    return a == b and frames[0] == frames[1]


def _reference() -> object:
    try:
        import tests.reference_verify as reference
    except ImportError as e:
        raise SystemExit(
            "verify --before and --legacy time tests/reference_verify.py: run from the repository root "
            f"with PYTHONPATH=. ({e})"
        ) from None
    return reference


def _ways(legacy: bool, before: bool) -> dict[str, Way]:
    ways: dict[str, Way] = {"full": _full, "new": verify}
    if before:
        ways = {"before": _reference().shelfworld_verify, **ways}
    if legacy:
        ways = {"old": _reference().legacy_verify, **ways}
    return ways


def _cpu_ms(fn: Callable[..., object], *args: object) -> float:
    t0 = time.process_time()
    fn(*args)
    return (time.process_time() - t0) * 1e3


def _build_new(inst: Instance, sizes: np.ndarray, p: np.ndarray, cfg: PhysicsConfig) -> None:
    _physics._Scene(inst.shelf, *_physics._checked_quickly(sizes, p), cfg).close()


def _build_before(inst: Instance, sizes: np.ndarray, p: np.ndarray, cfg: PhysicsConfig) -> None:
    _physics.ShelfWorld(inst.shelf, sizes, p, cfg).reader()


def _steps(raw: object, h: float, steps: int) -> None:
    step = _physics._chipmunk.cpSpaceStep
    for _ in range(steps):
        step(raw, h)


def _profile_one(
    parts: dict[str, list[float]],
    way: str,
    inst: Instance,
    p: np.ndarray,
    verdict: Verdict,
    tol: Tolerances,
    reference: object,
) -> None:
    """Time one placement's parts the way ``way`` computes them."""
    cfg, sizes = tol.physics, inst.sizes
    if way == "new":
        parts["geometry"].append(_cpu_ms(_geometry_violations, inst, p, tol, sizes))
    else:
        parts["geometry"].append(_cpu_ms(reference._shelfworld_geometry_violations, inst, p, tol))
    if verdict.stability is None:
        parts["world build"].append(0.0)
        parts["stepping"].append(0.0)
        return
    h, steps = cfg.frame_dt / cfg.substeps, verdict.stability.frames * cfg.substeps
    if way == "new":
        parts["world build"].append(_cpu_ms(_build_new, inst, sizes, p, cfg))
        with _physics._Scene(inst.shelf, *_physics._checked_quickly(sizes, p), cfg) as scene:
            parts["stepping"].append(_cpu_ms(_steps, scene.space, h, steps))
    else:
        parts["world build"].append(_cpu_ms(_build_before, inst, sizes, p, cfg))
        world = _physics.ShelfWorld(inst.shelf, sizes, p, cfg)
        parts["stepping"].append(_cpu_ms(_steps, world.space._space, h, steps))


def _profile(mix: list[tuple[str, Instance, np.ndarray]], verdicts: list[Verdict], before: bool) -> dict:
    """Mean CPU ms per call of geometry, world build (input checks, construction, teardown) and
    stepping (the frames the call ran, in a fresh world), for new and before, interleaved."""
    tol = Tolerances()
    reference = _reference() if before else None
    parts: dict[str, dict[str, list[float]]] = {
        way: {"geometry": [], "world build": [], "stepping": []} for way in ("new", "before")[: 1 + before]
    }
    for k, ((_, inst, p), verdict) in enumerate(zip(mix, verdicts, strict=True)):
        for way in list(parts) if k % 2 == 0 else list(parts)[::-1]:  # alternating, as the calls were
            _profile_one(parts[way], way, inst, p, verdict, tol, reference)
    return {way: {part: float(np.mean(t)) for part, t in by.items()} for way, by in parts.items()}


def _one_n(args: Args, n_books: int, n: int) -> list[Row]:
    mix = placement_mix(n, args.seed, n_books)
    ways = _ways(args.legacy, args.before)
    for _, inst, p in mix[: args.warmup]:
        for way in ways.values():
            way(inst, p)
    ms: dict[str, list[float]] = {label: [] for label in ways}
    same, exact, identical_before, frames, skipped, worst = 0, 0, 0, [], 0, 0.0
    disagree: Counter[str] = Counter()
    news: list[Verdict] = []
    order = list(ways.items())
    for k, (family, inst, p) in enumerate(mix):
        verdicts = {}
        for label, way in order if k % 2 == 0 else order[::-1]:
            t0 = time.process_time()
            verdicts[label] = way(inst, p)
            ms[label].append((time.process_time() - t0) * 1e3)
        full, new = verdicts["full"], verdicts["new"]
        news.append(new)
        if "old" in verdicts:
            exact += verdicts["old"] == full
        if "before" in verdicts:
            identical_before += identical(verdicts["before"], new)
        if _agree(full, new):
            same += 1
        else:
            disagree[family] += 1
        if new.stability is None:
            skipped += full.stability is not None
        else:
            frames.append(new.stability.frames)
            worst = max(worst, float(np.abs(new.stability.displacement - full.stability.displacement).max()))
    by_n = {"n_books": n_books}
    rows = [Row("placements", n, "", {"families": ",".join(PLACEMENT_FAMILIES), "seed": args.seed, **by_n})]
    for label, t in ms.items():
        rows += spread(t, "ms", way=label, clock="process CPU", **by_n)
    new_ms = np.array(ms["new"])
    for label in [w for w in ways if w != "new"]:
        base = np.array(ms[label])
        over = {"over": label, **by_n}
        rows += [
            Row("speedup_median", float(np.median(base) / np.median(new_ms)), "x", over),
            Row("speedup_p90", float(np.percentile(base, 90) / np.percentile(new_ms, 90)), "x", over),
            Row("speedup_total", float(base.sum() / new_ms.sum()), "x", over),
        ]
    n_frames = int(round(Tolerances().settle_time / Tolerances().physics.frame_dt))
    early = int(np.sum(np.array(frames) < n_frames))
    passed = sum(v.success for v in news)
    rows += [
        share("verified", passed, n, what="new verdict success", **by_n),
        share("physics_skipped", skipped, n, why="geometry failed", **by_n),
        share("stopped_early", early, len(frames), of_what="simulated placements", **by_n),
        Row(
            "median_frames",
            float(np.median(frames)) if frames else None,
            "frames",
            {"full_settle": n_frames, **by_n},
        ),
        share("agree", same, n, ways="new vs full", **by_n),
        Row("max_displacement_diff", worst, "px", {"ways": "new vs full", "where": "both simulated", **by_n}),
    ]
    rows += [Row("disagree", k, "", {"family": f, **by_n}) for f, k in sorted(disagree.items())]
    if "old" in ways:
        rows.append(share("identical", exact, n, ways="full vs old", what="whole verdict", **by_n))
    if "before" in ways:
        rows += [
            Row(
                "ratio_median",
                float(np.median(new_ms) / np.median(ms["before"])),
                "x",
                {"of": "new/before", **by_n},
            ),
            Row(
                "ratio_p90",
                float(np.percentile(new_ms, 90) / np.percentile(ms["before"], 90)),
                "x",
                {"of": "new/before", **by_n},
            ),
            share(
                "identical", identical_before, n, ways="new vs before", what="whole verdict, bitwise", **by_n
            ),
            Row("verdicts_differ", n - identical_before, "", {"ways": "new vs before", **by_n}),
        ]
    if args.profile:
        profile = _profile(mix, news, args.before)
        for way, by_part in profile.items():
            total = float(np.mean(ms[way]))
            measured = sum(by_part.values())
            for part, value in [*by_part.items(), ("other", total - measured), ("total", total)]:
                rows.append(Row("profile_mean", value, "ms", {"way": way, "part": part, **by_n}))
    return rows


@suite("verify", Args)
def run(args: Args) -> list[Row]:
    """Interleaved CPU time per verify of each way on the placement mix, and the verdicts' agreement."""
    rows: list[Row] = []
    for i, n_books in enumerate(args.n_books):
        rows += _one_n(args, n_books, args.n if i == 0 else args.n_more)
    return rows
