"""BookPlace-v0 / -v1: insert one book into a shelf of N books, moving the others as little as possible."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bookshelf_env.gap import default_placement
from bookshelf_env.generator import GeneratorConfig, sample_instance
from bookshelf_env.geometry import Shelf
from bookshelf_env.instance import Instance
from bookshelf_env.render import HumanWindow, render_scene
from bookshelf_env.verify import Tolerances, Verdict, verify

FAILURE_REWARD = -2.0  # any failed placement; every success earns more (at least -1)

REWARD_MODES = ("sparse", "dense")
ACTION_MODES = ("absolute", "delta")

# Dense reward: a px amount counts in units of this length; rad and cos θ amounts count as they are.
DENSE_LENGTH_PX = 50.0
_DENSE_UNIT = {
    "overlap": DENSE_LENGTH_PX,
    "outside_shelf": DENSE_LENGTH_PX,
    "not_on_floor": DENSE_LENGTH_PX,
    "moved_by_physics": DENSE_LENGTH_PX,
    "turned_by_physics": 1.0,
    "fell_off_floor": 1.0,
}


@dataclass(frozen=True)
class DeltaScale:
    """The delta action mode's step per action unit: an action entry of ±1 moves a pose by this."""

    x_px: float = 20.0
    y_px: float = 10.0
    theta_rad: float = 0.25

    def __post_init__(self) -> None:
        for name in ("x_px", "y_px", "theta_rad"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not np.isfinite(value) or value <= 0:
                raise ValueError(f"DeltaScale.{name} must be a finite number > 0, got {value!r}")

    def as_array(self) -> np.ndarray:
        """(3,) px, px, rad per action unit."""
        return np.array([self.x_px, self.y_px, self.theta_rad])


def violation_score(verdict: Verdict) -> float:
    """Σ of the verdict's violation amounts, each in its unit (px / 50, rad, 1 for a fall; an
    ``upside_down`` amount cos θ < 0 counts as -cos θ); 0 when there is none."""
    total = 0.0
    for v in verdict.violations:
        amount = -v.amount if v.kind == "upside_down" else v.amount / _DENSE_UNIT.get(v.kind, 1.0)
        total += max(float(amount), 0.0) if np.isfinite(amount) else np.inf
    return total


def dense_reward(verdict: Verdict, scale: float) -> float:
    """The dense reward of a verdict: the sparse one on success, else ``-1 - S / (1 + S)`` in (-2, -1)
    with S = :func:`violation_score` (``-2`` when S is infinite)."""
    if verdict.success:
        return -verdict.cost / scale
    score = violation_score(verdict)
    return float(FAILURE_REWARD) if not np.isfinite(score) else -1.0 - score / (1.0 + score)


def placement_to_action(placement: np.ndarray, shelf: Shelf) -> np.ndarray:
    """Flat float32 action in [-1, 1] for an (N+1, 3) placement.

    x ∈ [-W/2, W/2] maps to [-1, 1], y ∈ [0, H] to [-1, 1], θ ∈ [-π/2, π/2] to [-1, 1];
    values outside those ranges map outside [-1, 1] (the env clips them).
    """
    p = np.asarray(placement, dtype=float).reshape(-1, 3)
    scaled = np.column_stack(
        [p[:, 0] / (shelf.width / 2), p[:, 1] / (shelf.height / 2) - 1.0, p[:, 2] / (np.pi / 2)]
    )
    return scaled.ravel().astype(np.float32)


def action_to_placement(action: np.ndarray, shelf: Shelf, n_books: int) -> np.ndarray:
    """Inverse of :func:`placement_to_action`: an (N+1, 3) float64 placement."""
    a = np.asarray(action, dtype=float)
    if a.size != 3 * (n_books + 1):
        raise ValueError(
            f"an action for N = {n_books} stored books has {3 * (n_books + 1)} entries "
            f"((N+1) books × x, y, θ), got shape {a.shape}"
        )
    a = a.reshape(-1, 3)
    return np.column_stack(
        [a[:, 0] * (shelf.width / 2), (a[:, 1] + 1.0) * (shelf.height / 2), a[:, 2] * (np.pi / 2)]
    )


class BookPlaceEnv(gym.Env):
    """Place a book on a shelf that already holds N books, keeping every book stable.

    ## Description
    A 2-D shelf holds N books (N = 3 by default) that settled under gravity in pymunk: upright,
    lying on a side or leaning on a neighbour or a wall. A robot holds one more book. The agent
    proposes, in one step, the poses of all N + 1 books. The placement is judged by
    ``bookshelf_env.verify``: exact geometry (no overlap, inside the shelf, on the floor, right
    side up) and a pymunk stability test. Instances come from the paper's generator: settle N + 1
    random books, take the most upright one out, settle the rest (Lin, Fernandez, Hong, 2024).

    ## Action Space
    ``Box(-1, 1, (3(N+1),), float32)``: for each book (stored books in index order, then the book in
    hand) three entries x, y, θ. Out-of-range actions are clipped to the box; ``info["clipped"]``
    says so. ``info["placement"]`` is the (N+1, 3) placement the action stands for.

    * ``action_mode="absolute"`` (default, the paper's): the poses themselves, scaled to [-1, 1]
      (see :func:`placement_to_action`): x ∈ [-W_s/2, W_s/2], y ∈ [0, H_s], θ ∈ [-π/2, π/2].
    * ``action_mode="delta"``: a displacement from the default placement
      ``bookshelf_env.gap.default_placement(instance)``: placement = default + action × scale,
      with scale ``DeltaScale()`` = (20 px, 10 px, 0.25 rad) per action unit for (x, y, θ). The
      default keeps every stored book at its Θ pose and puts the book in hand upright on the floor
      in the middle of the widest free gap that fits it with 1 px to spare on each side (as
      ``solvers.constructive.gap_placement``); with no such gap, on the floor at the shelf's centre
      (x = 0), upright, or lying if it is taller than the shelf. The zero action is exactly that
      placement.

    ## Observation Space
    ``Box((5N+2,), float32)``, Θ:

    | index | meaning | unit | range |
    |---|---|---|---|
    | 5i | x-centre of stored book i | px | [-W_s/2, W_s/2] |
    | 5i+1 | y-centre of stored book i | px | [0, H_s] |
    | 5i+2 | angle of stored book i (CCW, 0 upright) | rad | [-π/2, π/2] |
    | 5i+3 | height of stored book i | px | height range |
    | 5i+4 | width of stored book i | px | width range |
    | 5N | height of the book in hand | px | height range |
    | 5N+1 | width of the book in hand | px | width range |

    The shelf (176 × 110 px for N = 3) is fixed by the config, not observed.

    ## Rewards
    Success is the verifier's verdict (``info["verdict"].success``, also ``info["success"]``) in
    both modes; the reward mode only changes what a failure pays.

    * ``reward_mode="sparse"`` (default, the paper's): a successful placement earns
      ``-cost / (N (W_s² + H_s²))`` in [-1, 0], where cost is the squared displacement of the
      stored books' centres in px. A failed one earns ``FAILURE_REWARD`` (-2), as does a
      non-finite action.
    * ``reward_mode="dense"``: a success earns the same as in sparse mode. A failure earns
      ``-1 - S / (1 + S)`` in (-2, -1), where ``S = Σ_v a_v / u_v`` sums the verdict's violation
      amounts, each over its unit u: 50 px for ``overlap``, ``outside_shelf``, ``not_on_floor``
      and ``moved_by_physics``, 1 rad for ``turned_by_physics``, 1 for ``fell_off_floor`` (amount
      1) and ``-cos θ`` for ``upside_down``. Any success is therefore better than any failure, and
      a smaller violation earns more. The stability test runs only when the geometry passes, so a
      geometric failure is scored by its geometric violations alone. A non-finite action earns -2.
      The range of both modes is [-2, 0].

    ## Starting State
    A fresh instance from ``sample_instance(self.np_random, generator_config)``, or the instance
    passed as ``options={"instance": Instance | dict}``.

    ## Episode End
    Every episode is one step: ``terminated=True``, ``truncated=False``. ``info`` holds the
    ``Verdict`` (``None`` for a non-finite action, with ``info["invalid_action"]`` saying why) and
    ``info["success"]``, the verdict's success (False for a non-finite action).

    ## Arguments
    ``gym.make("BookPlace-v0", n_books=3, generator_config=None, tolerances=None,
    render_mode=None, reward_mode="sparse", action_mode="absolute", delta_scale=None)``:

    * ``render_mode="rgb_array"`` draws the scene, marking each violation the verdict names
      (``bookshelf_env.render.VIOLATION_COLOURS``: overlaps red, books moved by physics magenta,
      ...). ``render_mode="human"`` shows the same picture in a pygame window at every reset and
      step (the ``human`` extra; headless: ``SDL_VIDEODRIVER=dummy``).
    * ``reward_mode``: ``"sparse"`` or ``"dense"`` (see Rewards).
    * ``action_mode``: ``"absolute"`` or ``"delta"`` (see Action Space).
    * ``delta_scale``: a ``DeltaScale`` (px, px, rad per action unit) for the delta mode; None is
      ``DeltaScale()``. Passing one with ``action_mode="absolute"`` is an error.
    * ``tolerances``: the verifier's ``Tolerances``, or a preset's name (``"v0"``, ``"v1"``); None
      is ``"v0"``. ``BookPlace-v1`` is this env with ``tolerances="v1"``.

    Vector envs: the default autoreset of ``gym.make_vec`` (next step) spends every other step on
    a reset that pays 0.0 and is not an episode. Use ``gym.make_vec("BookPlaceVec-v0", n,
    **env_kwargs)`` or ``bookshelf_env.make_vec_env(n, **env_kwargs)``, which reset on the same
    step, or pass ``vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}`` with
    ``vectorization_mode="sync"`` or ``"async"`` to ``gym.make_vec("BookPlace-v0", ...)``.

    ## Version History
    * v1: v0 with the verifier's ties settled (``Tolerances.v1()``, issue 14): a book within
      ε_θ = 0.05 of upright or lying may move by what falling flat takes (δ + tilt·√(W² + H²)/2
      + 1 px) instead of 3 px, and a lowest vertex may sit δ + 1e-3 px above the floor. Of 2582
      verdicts measured (solver placements and before-scenes) it changes 15, all fail → pass ties
      (BENCHMARKS.md, "The verifier's ties (issue 14)"). Generator, physics, rewards and actions
      are v0's.
    * v0: the paper's generator and settings, verify tolerances as in ``Tolerances()``; the
      sparse reward and absolute action are the defaults; the dense reward and the delta action
      are named options that leave the default behaviour unchanged; ``render_mode="human"``
      only shows what ``"rgb_array"`` draws.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 2}

    def __init__(
        self,
        n_books: int = 3,
        generator_config: GeneratorConfig | None = None,
        tolerances: Tolerances | str | None = None,
        render_mode: str | None = None,
        reward_mode: str = "sparse",
        action_mode: str = "absolute",
        delta_scale: DeltaScale | None = None,
    ) -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
        if delta_scale is not None and not isinstance(delta_scale, DeltaScale):
            raise TypeError(f"delta_scale must be a DeltaScale or None, got {type(delta_scale).__name__}")
        if delta_scale is not None and action_mode != "delta":
            raise ValueError(
                f"delta_scale applies to action_mode='delta' only, got action_mode={action_mode!r}"
            )
        if generator_config is None:
            generator_config = GeneratorConfig(n_books=n_books)
        elif generator_config.n_books != n_books:
            raise ValueError(
                f"n_books={n_books} disagrees with generator_config.n_books={generator_config.n_books}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        self.n_books = n_books
        self.generator_config = generator_config
        if isinstance(tolerances, str):
            tolerances = Tolerances.preset(tolerances)
        elif tolerances is not None and not isinstance(tolerances, Tolerances):
            raise TypeError(
                f"tolerances must be a Tolerances, a preset name or None, got {type(tolerances).__name__}"
            )
        self.tolerances = tolerances or Tolerances()
        self.render_mode = render_mode
        self.reward_mode = reward_mode
        self.action_mode = action_mode
        self.delta_scale = delta_scale or DeltaScale()
        self.shelf = generator_config.resolved_shelf
        (w_lo, w_hi), (h_lo, h_hi) = generator_config.width_range, generator_config.height_range
        book_lo = [-self.shelf.width / 2, 0.0, -np.pi / 2, h_lo, w_lo]
        book_hi = [self.shelf.width / 2, self.shelf.height, np.pi / 2, h_hi, w_hi]
        low = np.array(book_lo * n_books + [h_lo, w_lo], dtype=np.float32)
        high = np.array(book_hi * n_books + [h_hi, w_hi], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (3 * (n_books + 1),), dtype=np.float32)
        self.instance: Instance | None = None
        self._placement: np.ndarray | None = None
        self._verdict: Verdict | None = None
        self._done = True
        self._default: np.ndarray | None = None
        self._window = HumanWindow(fps=self.metadata["render_fps"]) if render_mode == "human" else None

    def to_placement(self, action: np.ndarray) -> np.ndarray:
        """The (N+1, 3) placement a (clipped) action stands for in this env's action mode."""
        if self.instance is None:
            raise RuntimeError("call reset() first: the placement depends on the instance")
        if self.action_mode == "absolute":
            return action_to_placement(action, self.shelf, self.n_books)
        a = np.asarray(action, dtype=float).reshape(-1, 3)
        return self._default + a * self.delta_scale.as_array()

    def default_placement(self) -> np.ndarray:
        """The zero action's placement in delta mode (see Action Space); a copy."""
        if self.instance is None:
            raise RuntimeError("call reset() first: the default placement depends on the instance")
        return default_placement(self.instance)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` accepts only ``"instance"`` (an Instance or its dict)."""
        if seed is not None and (
            not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0
        ):
            raise ValueError(f"reset's seed must be None or an int >= 0, got {seed!r}")
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"instance"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; accepted: ['instance']")
        if "instance" in options:
            instance = options["instance"]
            if isinstance(instance, dict):
                instance = Instance.from_dict(instance)
            if not isinstance(instance, Instance):
                raise TypeError(
                    f"options['instance'] must be an Instance or its dict, got {type(instance)!r}"
                )
            if instance.n_books != self.n_books or instance.shelf != self.shelf:
                raise ValueError(
                    f"the instance has N = {instance.n_books} on a {instance.shelf} shelf; this env "
                    f"has N = {self.n_books} on {self.shelf}"
                )
        else:
            instance = sample_instance(self.np_random, self.generator_config)
        obs = instance.theta.astype(np.float32)
        if not self.observation_space.contains(obs):
            raise ValueError(f"the instance's Θ {obs.tolist()} lies outside the observation space")
        self.instance, self._placement, self._verdict, self._done = instance, None, None, False
        self._default = default_placement(instance) if self.action_mode == "delta" else None
        if self.render_mode == "human":
            self.render()
        return obs, {"instance": instance}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Judge one placement of all books; the episode then ends."""
        if self.instance is None or self._done:
            raise RuntimeError("call reset() before step(): every BookPlace episode is one step long")
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(f"action must be an array of {self.action_space.shape[0]} numbers: {e}") from e
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action must have shape {self.action_space.shape} (N+1 books × x, y, θ in [-1, 1]), "
                f"got {a.shape}"
            )
        self._done = True
        obs = self.instance.theta.astype(np.float32)
        info: dict[str, Any] = {"instance": self.instance, "clipped": False, "success": False}
        if not np.all(np.isfinite(a)):
            info.update(verdict=None, invalid_action="the action has NaN or infinite entries")
            return obs, float(FAILURE_REWARD), True, False, info
        clipped = np.clip(a, -1.0, 1.0)
        info["clipped"] = bool(np.any(clipped != a))
        placement = self.to_placement(clipped)
        # a rendered infeasible placement still shows where physics moves the books (magenta rings)
        physics = "always" if self.render_mode is not None else "if_feasible"
        verdict = verify(self.instance, placement, self.tolerances, physics=physics)
        self._placement, self._verdict = placement, verdict
        info.update(verdict=verdict, placement=placement, success=verdict.success)
        scale = self.n_books * (self.shelf.width**2 + self.shelf.height**2)
        if self.reward_mode == "dense":
            reward = dense_reward(verdict, scale)
        else:
            reward = -verdict.cost / scale if verdict.success else FAILURE_REWARD
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), True, False, info

    def render(self) -> np.ndarray | None:
        """The current scene as an RGB array (``render_mode="rgb_array"``); shown in the window and
        None with ``render_mode="human"``; None without a render mode."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        if self.instance is None:
            raise RuntimeError("call reset() before render()")
        frame = render_scene(self.instance, self._placement, self._verdict)
        if self._window is not None:
            self._window.show(frame)
            return None
        return frame

    def close(self) -> None:
        """Close the pygame window of ``render_mode="human"``, if one is open."""
        if self._window is not None:
            self._window.close()
        super().close()
