"""Plug your own warm-start proposer into SolverPolicy and evaluate.py: the whole recipe.

    python examples/plug_in_proposer.py --n-test 20 --out runs/plugin

A proposer is any object with ``propose(theta, k) -> list`` of candidates, best first, that the
solver accepts as initial guesses: for the MPCC an (N+1, 3) placement, a full solution vector x,
or a guess name; for the pinned QP a binary vector. ``SolverPolicy`` tries them in order, stops at
the first one ``verify`` accepts and counts the trials; ``evaluate.register_method`` puts the
policy in the benchmark table.

This proposer needs no training. It rebuilds the instance from Θ, leaves the stored books where
they are, and stands the in-hand book upright in the middle of each free stretch of floor, widest
first, even where it does not fit: the MPCC then pushes the neighbours aside. Learned proposers
(``learners.knn.KNNProposer``, ``learners.coco.CoCoProposer``, ``learners.bc.BCProposer``, or an
SB3 model wrapped like ``examples/sb3_ppo.py`` does) plug in the same way.
"""

from __future__ import annotations

import argparse

import numpy as np

import evaluate
from bookshelf_env import Instance, Shelf
from bookshelf_env.geometry import vertices
from solvers.mpcc import MPCCSolver
from solvers.policy import SolverPolicy


class GapProposer:
    """Θ → stored books unmoved, the in-hand book upright in each floor gap, widest gap first."""

    def __init__(self, shelf: Shelf | None = None) -> None:
        self.shelf = shelf or Shelf()

    def fit(self, data=None) -> GapProposer:
        return self  # nothing to learn

    def propose(self, theta: np.ndarray, k: int) -> list[np.ndarray]:
        inst = Instance.from_theta(theta, self.shelf)
        spans = sorted((v[:, 0].min(), v[:, 0].max()) for v in vertices(inst.sizes[:-1], inst.stored_poses))
        edges = [self.shelf.left, *[e for span in spans for e in span], self.shelf.right]
        gaps = sorted(((edges[i + 1] - edges[i], (edges[i] + edges[i + 1]) / 2)
                       for i in range(0, len(edges), 2)), reverse=True)  # fmt: skip
        height = inst.in_hand.height
        return [np.vstack([inst.stored_poses, [x, height / 2, 0.0]]) for _, x in gaps[:k]]


def make_policy(args: evaluate.Args, size: int) -> SolverPolicy:
    """What evaluate.py calls once per worker: a fresh solver behind the proposer."""
    return SolverPolicy(MPCCSolver(), proposer=GapProposer(), k=3)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n-test", type=int, default=20)
    parser.add_argument("--out", default="runs/plugin")
    ns = parser.parse_args(argv)
    evaluate.register_method(
        "mpcc_gaps",
        evaluate.Method("Gap-guess MPCC (example)", "in-hand book in each gap, top 3", "IPOPT", make_policy),
        overwrite=True,
    )
    evaluate.main(["--methods", "constructive", "mpcc_gaps", "--n-test", str(ns.n_test), "--out", ns.out])


if __name__ == "__main__":
    main()
