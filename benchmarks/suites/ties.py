"""The verifier's ties (issue 14): how many verdicts each candidate rule changes, and whether they are real.

    python evaluate.py --methods constructive mpcc_manual mpcc_constructive admm --n-test 400 \\
        --jobs 1 --pictures 0 --out runs/ties
    python benchmarks/run.py ties --results runs/ties/results.jsonl

Every record with a placement, and every instance's own before-scene, is judged by ``verify``
(``BookPlace-v0``) and, from one set of simulations, by each candidate rule:

- ``floor+1e-3``: the floor gap allowed is δ + 1e-3 px (solver tolerance: the MPCC puts points at δ + 2e-4);
- ``settle-first``: settle 1 s, then the 3 px / 0.1 rad limits apply to the motion over a further 1 s;
- ``limit-all``: every book may move max(3, δ + ε·√(W²+H²)/2 + m) px, m = 1 px (ε = asin 0.05);
- ``limit-flat``: the same limit only for books within ε of upright or lying (sin of the tilt at most
  0.05 + 1e-3: the books whose ordinary settling is falling flat), 3 px for leaning books;
- ``limit-tilt``: as ``limit-flat`` with the book's own tilt (≤ ε) in place of ε;
- ``friction-0.8``: also stable with every contact's friction × 0.8;
- ``v1``: ``Tolerances.v1()`` itself (verify with the BookPlace-v1 preset).

A changed verdict is then judged on the scene's physics, not on any rule: a fail → pass change is
*real* (the rule hides a failure) if a book slid or tipped beyond what the model's tolerances
explain (more than the ``limit-tilt`` bound, or it turned > 0.1 rad), is still moving after the
first second (> 0.1 px between 1 s and 3 s), or the rule itself rejects the scene in a perturbed
world (10 substeps × 50 iterations, friction × 0.8 or × 1.2, or a 3 s horizon); else it is a
*tie*. A pass → fail change is *real* if the v0 rule rejects the scene in a perturbed world at the
nominal friction (10 substeps × 50 iterations, or a 3 s horizon), else *margin only*.

Rows: passes per source and rule, the changed verdicts of each rule by class, one row per changed
verdict (scene, rule, its physics), the ``limit-tilt`` margin sweep, and the verdicts that flip in
a perturbed world for v0 and v1. ``--scenes-json`` keeps every judged scene.
"""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from harness import Row, suite

from bookshelf_env import Instance, PhysicsConfig, Tolerances, verify
from bookshelf_env.geometry import vertices
from bookshelf_env.physics import ShelfWorld
from bookshelf_env.verify import _geometry_violations


@dataclass(frozen=True)
class Args:
    results: tuple[Path, ...] = field(
        default=(Path("runs/ties/results.jsonl"),), metadata={"help": "evaluate.py results.jsonl files"}
    )
    limit: int = field(default=0, metadata={"help": "judge only the first this many records (0: all)"})
    scenes_json: Path | None = field(default=None, metadata={"help": "write every judged scene here"})

    def __post_init__(self) -> None:
        if self.limit < 0:
            raise ValueError(f"ties needs limit >= 0, got {self.limit}")


EPS_RAD = float(np.arcsin(0.05))  # the model's ε_θ = 0.05 on sin θ, as an angle
FLAT_SIN = 0.05 + 1e-3  # flat: sin(tilt) within ε_θ and a solver tolerance (MPCC points reach 0.0502)
DELTA_PX = 1.5
MARGIN_PX = 1.0
MARGIN_SWEEP = (0.5, 1.0, 2.0, 4.0, 6.0)
PERTURBATIONS = ("fine", "friction x0.8", "friction x1.2", "3 s")
LIMIT_PX, LIMIT_RAD = 3.0, 0.1
STILL_PX = 0.1  # motion between 1 s and 3 s beyond this: still moving
FLOOR_SLACK_PX = 1e-3


def _scaled_friction(cfg: PhysicsConfig, factor: float) -> PhysicsConfig:
    """Every contact's friction × factor (pymunk multiplies the two shapes': scale both by √factor)."""
    root = float(np.sqrt(factor))
    return replace(cfg, book_friction=cfg.book_friction * root, wall_friction=cfg.wall_friction * root)


BASE = PhysicsConfig()
VARIANTS: dict[str, PhysicsConfig] = {
    "fine": replace(BASE, substeps=10, iterations=50),
    "friction x0.8": _scaled_friction(BASE, 0.8),
    "friction x1.2": _scaled_friction(BASE, 1.2),
}


@dataclass(frozen=True)
class Trace:
    """Per-book motion of one simulation: from the start to 1 s, 2 s, 3 s, and from 1 s to 2 s / 3 s."""

    disp: np.ndarray  # (3, B) px from the start at 1, 2, 3 s
    rot: np.ndarray  # (3, B) rad from the start
    on_floor: np.ndarray  # (3, B)
    window_disp: np.ndarray  # (2, B) px from the 1 s pose to 2 s, 3 s
    window_rot: np.ndarray  # (2, B)


def trace(inst: Instance, placement: np.ndarray, cfg: PhysicsConfig, seconds: int = 3) -> Trace:
    """Simulate ``seconds`` s in a fresh world (as verify's stability test), sampling every second."""
    world = ShelfWorld(inst.shelf, inst.sizes, placement, cfg)
    frames = int(round(1 / cfg.frame_dt))
    start = world.poses()
    poses, floor = [], []
    for _ in range(seconds):
        for _ in range(frames):
            world.step_frame()
        poses.append(world.poses())
        floor.append(world.on_floor())
    poses_arr = np.array(poses)
    disp = np.linalg.norm(poses_arr[:, :, :2] - start[None, :, :2], axis=2)
    rot = np.abs(poses_arr[:, :, 2] - start[None, :, 2])
    wdisp = np.linalg.norm(poses_arr[1:, :, :2] - poses_arr[0][None, :, :2], axis=2)
    wrot = np.abs(poses_arr[1:, :, 2] - poses_arr[0][None, :, 2])
    return Trace(disp, rot, np.array(floor), wdisp, wrot)


def tilt(theta: np.ndarray) -> np.ndarray:
    """Angle to the nearest upright or lying orientation, rad."""
    t = np.abs((np.asarray(theta) + np.pi / 2) % np.pi - np.pi / 2)  # |θ| in [0, π/2]
    return np.minimum(t, np.pi / 2 - t)


def limits(inst: Instance, placement: np.ndarray, kind: str, margin: float = MARGIN_PX) -> np.ndarray:
    """(B,) displacement limits, px, of the per-book candidate rules."""
    half_diag = np.hypot(inst.sizes[:, 0], inst.sizes[:, 1]) / 2
    own = tilt(placement[:, 2])
    flat = np.sin(own) <= FLAT_SIN
    if kind == "limit-all":
        allow = np.full_like(own, EPS_RAD)
    elif kind == "limit-flat":
        allow = np.where(flat, EPS_RAD, 0.0)
    elif kind == "limit-tilt":
        allow = np.where(flat, own, 0.0)
    else:
        raise ValueError(kind)
    settle = np.maximum(LIMIT_PX, DELTA_PX + allow * half_diag + margin)
    return settle if kind == "limit-all" else np.where(flat, settle, LIMIT_PX)  # leaning books: 3 px


def stable_v0(t: Trace, horizon: int = 0) -> bool:
    """The v0 rule on the motion from the start to ``horizon`` + 1 s."""
    return bool(
        (t.disp[horizon] <= LIMIT_PX).all()
        and (t.rot[horizon] <= LIMIT_RAD).all()
        and t.on_floor[horizon].all()
    )


def stable_limit(t: Trace, lim: np.ndarray, horizon: int = 0) -> bool:
    return bool(
        (t.disp[horizon] <= lim).all() and (t.rot[horizon] <= LIMIT_RAD).all() and t.on_floor[horizon].all()
    )


def stable_settle_first(t: Trace) -> bool:
    """Settle 1 s, then the v0 limits on the motion over the next 1 s."""
    return bool(
        (t.window_disp[0] <= LIMIT_PX).all() and (t.window_rot[0] <= LIMIT_RAD).all() and t.on_floor[1].all()
    )


RULES = ("floor+1e-3", "settle-first", "limit-all", "limit-flat", "limit-tilt", "friction-0.8", "v1")


def judge(inst: Instance, placement: np.ndarray) -> dict:
    """Verdicts of v0 and of every candidate rule, the physics measurements, and the classification."""
    placement = np.asarray(placement, dtype=float)
    v0 = verify(inst, placement).success
    v1 = verify(inst, placement, Tolerances.v1()).success if hasattr(Tolerances, "v1") else v0
    geo = not _geometry_violations(inst, placement, Tolerances())
    geo_slack = not _geometry_violations(inst, placement, Tolerances(floor_gap_px=DELTA_PX + FLOOR_SLACK_PX))
    out: dict = {"v0": v0, "v1": v1, "geometry": geo, "geometry_slack": geo_slack}
    out["min_floor_gap"] = float(vertices(inst.sizes, placement)[..., 1].min(axis=1).max())
    if not geo_slack:
        out.update({rule: False for rule in RULES if rule != "v1"})
        return out
    nominal = trace(inst, placement, BASE, 3)
    variants = {name: trace(inst, placement, cfg, 2) for name, cfg in VARIANTS.items()}
    lim = {kind: limits(inst, placement, kind) for kind in ("limit-all", "limit-flat", "limit-tilt")}
    ok_v0 = stable_v0(nominal)
    out["v0_full_run"] = geo and ok_v0  # verify without its early stop; must equal v0
    out["floor+1e-3"] = ok_v0
    out["settle-first"] = geo and stable_settle_first(nominal)
    for kind, lk in lim.items():
        out[kind] = geo and stable_limit(nominal, lk)
    out["friction-0.8"] = geo and ok_v0 and stable_v0(variants["friction x0.8"])
    # the physics, for the classification of a changed verdict
    slid = not stable_limit(nominal, lim["limit-tilt"])
    moving = float(nominal.window_disp[1].max()) > STILL_PX
    out["max_disp"] = float(nominal.disp[0].max())
    out["max_rot"] = float(nominal.rot[0].max())
    out["excess_over_tilt_bound"] = float((nominal.disp[0] - lim["limit-tilt"]).max())
    out["still_moving_px"] = float(nominal.window_disp[1].max())
    out["slid"], out["moving"] = slid, moving
    # each rule under perturbed physics (fail -> pass: does the rule hold up?)
    perturbed_fail: dict[str, list[str]] = {}
    for rule in RULES:
        if rule in ("friction-0.8", "v1"):
            continue
        bad = []
        for name, t in variants.items():
            if rule == "settle-first":
                ok = stable_settle_first(t)
            elif rule.startswith("limit"):
                ok = stable_limit(t, lim[rule])
            else:
                ok = stable_v0(t)
            if not ok:
                bad.append(name)
        if rule == "settle-first":
            ok3 = bool(
                (nominal.window_disp[1] <= LIMIT_PX).all() and (nominal.window_rot[1] <= LIMIT_RAD).all()
            )
        elif rule.startswith("limit"):
            ok3 = stable_limit(nominal, lim[rule], 2)
        else:
            ok3 = stable_v0(nominal, 2)
        if not ok3:
            bad.append("3 s")
        perturbed_fail[rule] = bad
    perturbed_fail["v1"] = perturbed_fail["limit-tilt"]
    out["perturbed_fail"] = perturbed_fail
    # v0 at nominal friction in other engine settings (pass -> fail: is the failure real?)
    # the limit-tilt rule's margin: (passes, passes in every perturbed world and at 3 s) per margin
    sweep = {}
    for m in MARGIN_SWEEP:
        lm = limits(inst, placement, "limit-tilt", m)
        ok = geo and stable_limit(nominal, lm)
        robust = ok and stable_limit(nominal, lm, 2) and all(stable_limit(t, lm) for t in variants.values())
        sweep[m] = (ok, robust)
    out["margin_sweep"] = sweep
    out["v0_engine_fail"] = [
        n for n, ok in (("fine", stable_v0(variants["fine"])), ("3 s", stable_v0(nominal, 2))) if not ok
    ]
    return out


def classify(j: dict, rule: str) -> str | None:
    """None if the rule keeps the v0 verdict; else 'fail->pass real/tie' or 'pass->fail real/margin'."""
    if j[rule] == j["v0"]:
        return None
    if j[rule]:  # fail -> pass
        if "perturbed_fail" not in j:
            return "fail->pass tie"
        slid = j["slid"] and rule != "floor+1e-3"  # the floor rule keeps v0's motion limits
        real = slid or j["moving"] or bool(j["perturbed_fail"].get(rule))
        return "fail->pass real" if real else "fail->pass tie"
    return "pass->fail real" if j.get("v0_engine_fail") else "pass->fail margin only"


def scenes(
    paths: tuple[Path, ...], limit: int
) -> tuple[list[tuple[str, int, Instance, np.ndarray, bool | None]], int]:
    """Every record's placement and each instance's before-scene (once), and how many instances."""
    records = [json.loads(line) for path in paths for line in path.read_text().splitlines() if line.strip()]
    if limit:
        records = records[:limit]
    out: list[tuple[str, int, Instance, np.ndarray, bool | None]] = []
    seen: set[int] = set()
    for rec in records:
        inst = Instance.from_dict(rec["instance"])
        if rec["seed"] not in seen and inst.before_placement is not None:
            seen.add(rec["seed"])
            out.append(("before-scene", rec["seed"], inst, np.asarray(inst.before_placement), None))
        if rec.get("placement") is not None:
            out.append(
                (rec["method"], rec["seed"], inst, np.asarray(rec["placement"]), rec["verified_success"])
            )
    return out, len(seen)


@suite("ties", Args)
def run(args: Args) -> list[Row]:
    """Each candidate rule's verdicts against v0's on stored placements, and whether the changes are real."""
    for path in args.results:
        if not path.exists():
            raise SystemExit(f"ties: {path} does not exist (an evaluate.py results.jsonl is expected)")
    judged_scenes, n_before = scenes(args.results, args.limit)
    judged, mismatch = [], 0
    for source, seed, inst, placement, recorded in judged_scenes:
        j = judge(inst, placement)
        mismatch += recorded is not None and recorded != j["v0"]
        mismatch += "v0_full_run" in j and j["v0_full_run"] != j["v0"]
        j.update(source=source, seed=seed)
        judged.append(j)
    rows = [
        Row("scenes", len(judged), "", {"before_scenes": n_before}),
        Row("v0_mismatch", mismatch, "", {"what": "v0 recomputed against the record or the full run"}),
    ]
    for src in sorted({j["source"] for j in judged}, key=lambda s: (s != "before-scene", s)):
        group = [j for j in judged if j["source"] == src]
        rows.append(
            Row("passes", sum(j["v0"] for j in group), "", {"source": src, "rule": "v0", "of": len(group)})
        )
        rows += [
            Row("passes", sum(j[r] for j in group), "", {"source": src, "rule": r, "of": len(group)})
            for r in RULES
        ]
    for rule in RULES:
        c = Counter(classify(j, rule) for j in judged)
        rows.append(Row("changed", sum(v for k, v in c.items() if k), "", {"rule": rule}))
        rows += [
            Row("changed_by_class", c[k], "", {"rule": rule, "class": k})
            for k in ("fail->pass tie", "fail->pass real", "pass->fail real", "pass->fail margin only")
        ]
    for rule in RULES:
        for j in judged:
            c = classify(j, rule)
            if c is None:
                continue
            p = {
                "rule": rule,
                "source": j["source"],
                "seed": j["seed"],
                "change": c,
                "rule_fails_in": ",".join(j.get("perturbed_fail", {}).get(rule, [])) or "-",
                "v0_fails_in": ",".join(j.get("v0_engine_fail", [])) or "-",
            }
            rows += [
                Row("scene_max_disp", j.get("max_disp"), "px", p),
                Row("scene_over_tilt_bound", j.get("excess_over_tilt_bound"), "px", p),
                Row("scene_max_rot", j.get("max_rot"), "rad", p),
                Row("scene_still_moving", j.get("still_moving_px"), "px", p),
                Row("scene_floor_gap", j.get("min_floor_gap"), "px", p),
            ]
    for m in MARGIN_SWEEP:
        flips = [
            j["margin_sweep"][m]
            for j in judged
            if "margin_sweep" in j and not j["v0"] and j["margin_sweep"][m][0]
        ]
        rows += [
            Row("margin_fail_to_pass", len(flips), "", {"margin_px": m}),
            Row("margin_fail_to_pass_robust", sum(r for _, r in flips), "", {"margin_px": m}),
        ]
    for name, key, verdict_key, geometry_key in (
        ("v0", "floor+1e-3", "v0", "geometry"),
        ("v1 (its motion rule: limit-tilt)", "limit-tilt", "v1", "geometry_slack"),
    ):
        counts: Counter[str] = Counter()
        for j in judged:
            if not j[geometry_key] or "perturbed_fail" not in j:
                continue
            fails = set(j["perturbed_fail"][key])
            flips = fails if j[verdict_key] else set(PERTURBATIONS) - fails
            counts["scenes"] += 1
            counts["fine steps or 3 s"] += bool(flips & {"fine", "3 s"})
            counts["friction x1.2"] += "friction x1.2" in flips
            counts["friction x0.8"] += "friction x0.8" in flips
            counts["any"] += bool(flips)
        rows += [
            Row("flips_in_perturbed_world", v, "", {"rule": name, "world": k}) for k, v in counts.items()
        ]
    gaps = sorted(
        j["min_floor_gap"] for j in judged if DELTA_PX - 1e-3 < j["min_floor_gap"] <= DELTA_PX + 0.01
    )
    rows += [Row("floor_gap_near_delta", g, "px", {"rank": i}) for i, g in enumerate(gaps)]
    if args.scenes_json:
        args.scenes_json.write_text(json.dumps(judged, indent=1, default=float))
    return rows
