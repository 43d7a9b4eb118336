"""Plug your own warm-start proposer into a policy and evaluate.py: the whole recipe.

    python -m examples.plug_in_proposer --n-test 20 --out runs/plugin --jobs 2

Run it as a module from the repository root: the policy is registered by its import path
``examples.plug_in_proposer:gap_mpcc``, which this process and the worker processes resolve by
importing ``examples`` from there (``python examples/plug_in_proposer.py`` puts ``examples/``, not
the root, on the path, and the import fails). In your own package the path is your module's.

A proposer is any object with ``propose(theta, k) -> list`` of candidates, best first, that the
solver accepts as initial guesses: for the MPCC an (N+1, 3) placement, a full solution vector x,
or a guess name; for the pinned QP a binary vector. ``SolverPolicy`` tries them in order, stops at
the first one ``verify`` accepts and counts the trials; ``bookplace.register_policy`` gives the
policy a name, so ``make_policy("mpcc_gaps")`` and ``evaluate.py --methods mpcc_gaps`` build it.

This proposer needs no training. It rebuilds the instance from Θ, leaves the stored books where
they are, and stands the in-hand book upright in the middle of each free stretch of floor, widest
first, even where it does not fit: the MPCC then pushes the neighbours aside. Learned proposers
(``learners.knn.KNNProposer``, ``learners.coco.CoCoProposer``, ``learners.bc.BCProposer``, or an
SB3 model wrapped like ``examples/sb3_ppo.py`` does) plug in the same way.
"""

from __future__ import annotations

import argparse

import numpy as np

from bookplace import SolverPolicy, register_policy
from bookplace.commands import evaluate
from bookshelf_env import Instance, Shelf, shelf_for
from bookshelf_env.geometry import vertices
from solvers.mpcc import MPCCSolver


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


def gap_mpcc(*, n_books: int = 3, data=None, learner=None, k: int = 3) -> SolverPolicy:
    """The policy factory (what ``make_policy`` calls, once per worker process)."""
    shelf = shelf_for(n_books)  # Θ does not carry the shelf: derive it from N
    return SolverPolicy(MPCCSolver(), proposer=GapProposer(shelf), k=k, shelf=shelf)


def register() -> None:
    """Name the policy; the factory goes by import path, so worker processes find it too."""
    register_policy(
        "mpcc_gaps",
        "examples.plug_in_proposer:gap_mpcc",
        description="MPCC from the in-hand book in each floor gap, top 3 (example)",
        label="Gap-guess MPCC (example)",
        solver="IPOPT",
        overwrite=True,
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--n-test", type=int, default=20)
    parser.add_argument("--out", default="runs/plugin")
    parser.add_argument("--jobs", type=int, default=1)
    ns = parser.parse_args(argv)
    register()
    evaluate.main(
        ["--methods", "constructive", "mpcc_gaps", "--n-test", str(ns.n_test), "--out", ns.out,
         "--jobs", str(ns.jobs)]
    )  # fmt: skip


if __name__ == "__main__":
    main()
