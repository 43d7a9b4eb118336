"""Initial guesses for the MIBLP's solution vector x (formulation.md §6).

- zero: all zeros, the solver default (the paper's "zero initial guess");
- manual: the before-scene (the 4-book settled scene the generator knows). It is privileged
  information: the observation Θ does not carry it;
- theta: Θ's own stored poses, the in-hand book on the floor at the shelf's centre;
- from a placement: any (N+1, 3) array of poses, e.g. a neighbour's solution or Θ's own poses;
- from a solution vector: a stored x, checked and copied;
- :func:`initial_guess_vector` turns any of these (a name, a placement, an x, a SolveResult) into x0:
  the one entry point the MPCC, ADMM and Bonmin share.

From poses, every block of x is built exactly: p, R(θ), the vertices, modes by the §6 rule on
sin θ, and for each pair an exact separating line of the two fixed rectangles (the separating
axis of largest gap, ||a|| = 1, b halfway, left member on the ≤ side).

An in-hand book taller than the shelf cannot stand in it, and from an upright start (mode UP) the
MPCC never finds the lying mode: every named or placement guess lays such a book down on the floor
(:func:`lay_down_tall_in_hand`, mode LR) instead. Generated instances never have one (heights
50–90 px, shelf 110 px), so their guesses are unchanged.
"""

from __future__ import annotations

import numpy as np

from bookshelf_env.gap import in_hand_footprint
from bookshelf_env.geometry import vertices, wrap_angle
from bookshelf_env.instance import Instance
from solvers.model import BookshelfModel
from solvers.result import SolveResult

LYING_SIN = 0.95  # |sin θ| ≥ this: lying (§3 thresholds, ε_θ = 0.05)
UPRIGHT_SIN = 0.05  # |sin θ| ≤ this: upright
GUESS_NAMES = ("zero", "manual", "theta")  # "theta": Θ's own stored poses, in-hand at the centre
Guess = str | np.ndarray | SolveResult


def stored_mode(theta: float) -> str:
    """Mode of a stored book at angle θ: LL / LR lying, UP upright, else KL (θ > 0) / KR."""
    s = np.sin(theta)
    if s >= LYING_SIN:
        return "LL"
    if s <= -LYING_SIN:
        return "LR"
    if abs(s) <= UPRIGHT_SIN:
        return "UP"
    return "KL" if theta > 0 else "KR"


def in_hand_mode(theta: float) -> str:
    """Nearest of the in-hand book's modes LL / UP / LR (it never leans)."""
    s = np.sin(theta)
    return "LL" if s > 0.5 else "LR" if s < -0.5 else "UP"


def separating_line(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit normal a and offset b with aᵀv ≤ b on ``left``'s corners and ≥ b on ``right``'s.

    The candidate axes are the edge normals of both convex polygons, in both orientations; the one
    with the largest gap min(a·right) − max(a·left) is taken (the separating-axis theorem: it is
    positive iff the polygons are disjoint). b is halfway across the gap. Overlapping polygons get
    the axis of least penetration, which is the best any line can do.
    """
    n_left, n_right = _edge_normals(left), _edge_normals(right)
    axes = np.concatenate([n_left, -n_left, n_right, -n_right])  # each polygon's normals, both ways
    # one batched matrix-vector product per axis: bit-identical to ``left @ a`` axis by axis
    hi_left = (left[None] @ axes[:, :, None])[:, :, 0].max(axis=1)
    lo_right = (right[None] @ axes[:, :, None])[:, :, 0].min(axis=1)
    gaps = (lo_right - hi_left).tolist()
    best_gap, best_i = -np.inf, -1
    for i, gap in enumerate(gaps):  # the first axis that beats the best by more than 1e-12
        if gap > best_gap + 1e-12:
            best_gap, best_i = gap, i
    if best_i < 0:
        return np.array([1.0, 0.0]), 0.0
    return axes[best_i], 0.5 * (float(hi_left[best_i]) + float(lo_right[best_i]))


def _edge_normals(poly: np.ndarray) -> np.ndarray:
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def lay_down_tall_in_hand(instance: Instance, placement: np.ndarray) -> np.ndarray:
    """``placement`` (a copy) with the in-hand book lying on the floor if it is taller than the shelf.

    Lying means θ = −π/2 (mode LR: the angle ``wrap_angle`` gives every lying pose, so the mode and
    the rotation block of x agree), its centre half its width above the floor, its x moved just
    enough to keep it inside the shelf. A book that fits upright, or fits neither way, is left as
    it is.
    """
    out = np.array(placement, dtype=float)
    footprint = in_hand_footprint(instance)
    if footprint is None or footprint[2] == 0.0:
        return out
    length, y, _ = footprint
    shelf = instance.shelf
    x = float(np.clip(out[-1, 0], shelf.left + length / 2, shelf.right - length / 2))
    out[-1] = (x, y, -np.pi / 2)
    return out


def _in_hand_start(instance: Instance, placement: np.ndarray) -> tuple[np.ndarray, str]:
    """The named guesses' start: the in-hand book upright (mode UP) if it fits under the shelf's
    top, else laid down (:func:`lay_down_tall_in_hand`) in its lying mode."""
    if instance.in_hand.height <= instance.shelf.height:
        return np.asarray(placement, dtype=float), "UP"
    laid = lay_down_tall_in_hand(instance, placement)
    return laid, in_hand_mode(float(laid[-1, 2]))


def zero_guess(model: BookshelfModel) -> np.ndarray:
    """All zeros: the solver default."""
    return np.zeros(model.layout.n_vars)


def guess_from_placement(
    model: BookshelfModel,
    sizes: np.ndarray,
    placement: np.ndarray,
    in_hand: str | None = None,
) -> np.ndarray:
    """x built exactly from poses.

    Args:
        model: the MIBLP.
        sizes: (N+1, 2) widths and heights, stored books then the in-hand book.
        placement: (N+1, 3) poses x, y, θ, same order.
        in_hand: force the in-hand book's mode (e.g. ``"UP"``); default the nearest mode.
    """
    lay = model.layout
    sizes = np.asarray(sizes, dtype=float)
    placement = np.asarray(placement, dtype=float)
    if sizes.shape != (lay.n_bodies, 2) or placement.shape != (lay.n_bodies, 3):
        raise ValueError(
            f"need sizes ({lay.n_bodies}, 2) and placement ({lay.n_bodies}, 3) for N = "
            f"{lay.n_books}, got {sizes.shape} and {placement.shape}"
        )
    if not (np.all(np.isfinite(sizes)) and np.all(np.isfinite(placement))):
        raise ValueError("sizes and placement must be finite (no NaN or inf)")
    if in_hand is not None and in_hand not in lay.modes(lay.in_hand):
        raise ValueError(f"in_hand mode must be one of {lay.modes(lay.in_hand)}, got {in_hand!r}")
    poses = placement.copy()
    poses[:, 2] = wrap_angle(poses[:, 2])  # a rectangle is π-symmetric; keeps r00 = cos θ ≥ 0
    verts = vertices(sizes, poses)
    x = np.zeros(lay.n_vars)
    n_bodies = lay.n_bodies
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    # BOOK_FIELDS order per body: x, y, r00, r01, r10, r11, v1x, v1y, …, v4y (contiguous blocks)
    block = np.column_stack([poses[:, 0], poses[:, 1], c, -s, s, c, verts.reshape(n_bodies, -1)])
    x[: block.size] = block.ravel()
    for b in range(n_bodies):
        t = poses[b, 2]
        mode = (in_hand or in_hand_mode(t)) if b == lay.in_hand else stored_mode(t)
        x[lay.z(b, mode)] = 1.0
    for j, (left, right) in enumerate(lay.pairs):
        a, off = separating_line(verts[left], verts[right])
        at = lay.pair(j, "a0")  # a0, a1, b contiguous
        x[at], x[at + 1], x[at + 2] = a[0], a[1], off
    return x


def manual_guess(model: BookshelfModel, instance: Instance) -> np.ndarray:
    """The paper's manual guess: the before-scene's poses, modes by the §6 rule, in-hand upright
    (lying if it is taller than the shelf).

    Reads ``instance.before_placement``, privileged information the observation does not carry.

    Raises:
        ValueError: the instance has no before-scene (e.g. it was rebuilt from Θ alone).
    """
    if instance.before_placement is None:
        raise ValueError(
            "the manual guess needs instance.before_placement (the generator's before-scene); "
            "this instance has none, e.g. because it was built with Instance.from_theta. "
            "Use the zero guess or a guess from a placement instead."
        )
    placement, mode = _in_hand_start(instance, instance.before_placement)
    return guess_from_placement(model, instance.sizes, placement, in_hand=mode)


def guess_from_solution(model: BookshelfModel, x: np.ndarray) -> np.ndarray:
    """A copy of a stored solution vector, checked for shape and finiteness."""
    return model.check_x(x).copy()


def initial_guess_vector(model: BookshelfModel, instance: Instance, guess: Guess) -> np.ndarray:
    """x0 in ``model``'s layout for any guess the solvers accept (name, placement, x, SolveResult).

    A named or placement guess lays an in-hand book taller than the shelf down (module docstring);
    a solution vector is taken as it is.
    """
    if isinstance(guess, SolveResult):
        if guess.x is None:
            raise ValueError("a SolveResult used as a guess must carry its solution vector x")
        return guess_from_solution(model, guess.x)
    if isinstance(guess, str):
        if guess == "zero":
            return zero_guess(model)
        if guess == "manual":
            return manual_guess(model, instance)
        if guess == "theta":
            upright = np.vstack([instance.stored_poses, [0.0, instance.in_hand.height / 2, 0.0]])
            placement, mode = _in_hand_start(instance, upright)
            return guess_from_placement(model, instance.sizes, placement, in_hand=mode)
        raise ValueError(f"unknown guess name {guess!r}; known: {GUESS_NAMES}")
    arr = np.asarray(guess, dtype=float)
    if arr.shape == (instance.n_books + 1, 3):
        return guess_from_placement(model, instance.sizes, lay_down_tall_in_hand(instance, arr))
    if arr.ndim == 1:
        return guess_from_solution(model, arr)
    raise ValueError(
        f"a guess array must be an ({instance.n_books + 1}, 3) placement or an x of "
        f"{model.layout.n_vars} entries, got shape {arr.shape}"
    )
