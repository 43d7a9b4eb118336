"""The generator's throughput and acceptance, and the foundation's pass rates (issue 2).

One process draws instances with ``try_sample`` from ``--seed`` until ``--n`` are accepted, then
verifies each one's before-scene (timed, wall clock) and its constructive placement. Rows:
instances/s, the share of draws accepted, the all-straight share, verify latency on before-scenes,
and how many before-scenes and constructive placements pass ``verify`` (and how many of the
latter are gap placements, cost 0). ``--straight-accept-probability 1`` measures the natural
all-straight share that the generator's default 0.87 was set from.

    python benchmarks/run.py generator --n 1000
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
from harness import Row, share, spread, suite

from bookshelf_env import GeneratorConfig, verify
from bookshelf_env.generator import try_sample
from solvers.constructive import constructive_placement, gap_placement


@dataclass(frozen=True)
class Args:
    n: int = field(default=1000, metadata={"help": "instances to generate"})
    n_books: int = field(default=3, metadata={"help": "stored books N"})
    seed: int = field(default=0, metadata={"help": "seed of the one generator stream"})
    straight_accept_probability: float | None = field(
        default=None, metadata={"help": "override the all-straight acceptance (1.0: the natural share)"}
    )

    def __post_init__(self) -> None:
        if self.n < 1:
            raise ValueError(f"generator needs n >= 1, got {self.n}")


@suite("generator", Args)
def run(args: Args) -> list[Row]:
    """Instances/s of one process, acceptance, verify latency and pass rates of the foundation."""
    cfg = GeneratorConfig(n_books=args.n_books)
    if args.straight_accept_probability is not None:
        cfg = dataclasses.replace(cfg, straight_accept_probability=args.straight_accept_probability)
    rng = np.random.default_rng(args.seed)
    instances, draws = [], 0
    start = time.perf_counter()
    while len(instances) < args.n:
        draws += 1
        inst = try_sample(rng, cfg)
        if inst is not None:
            instances.append(inst)
    gen_s = time.perf_counter() - start
    verify_ms, before_ok, constructive_ok, gaps = [], 0, 0, 0
    for inst in instances:
        t0 = time.perf_counter()
        before_ok += verify(inst, inst.before_placement).success
        verify_ms.append((time.perf_counter() - t0) * 1e3)
        gaps += gap_placement(inst) is not None
        constructive_ok += verify(inst, constructive_placement(inst)).success
    straight = sum(bool(np.all(np.abs(i.stored_poses[:, 2]) <= cfg.straight_tilt)) for i in instances)
    n = len(instances)
    setting = {"n_books": args.n_books, "straight_accept_probability": cfg.straight_accept_probability}
    return [
        Row("throughput", n / gen_s, "instances/s", {**setting, "processes": 1}),
        share("accepted", n, draws, **setting, of_what="draws"),
        share("all_straight", straight, n, **setting),
        *spread(verify_ms, "ms", what="verify of the before-scene", clock="wall"),
        share("before_passes", before_ok, n),
        share("constructive_passes", constructive_ok, n),
        share("gap_placements", gaps, n, what="constructive placements with cost 0"),
    ]
