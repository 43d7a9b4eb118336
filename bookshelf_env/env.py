"""BookPlace-v0: insert one book into a shelf of N books, moving the others as little as possible."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from bookshelf_env.actions import (
    ACTION_MODES,
    RESIDUAL_SCALE,
    DeltaScale,
    action_to_placement,
    as_delta_scale,
    placement_to_action,
)
from bookshelf_env.gap import constructive_placement, default_placement
from bookshelf_env.generator import GeneratorConfig, sample_instance
from bookshelf_env.instance import Instance
from bookshelf_env.plain_kwargs import as_generator_config, as_tolerances
from bookshelf_env.pool import InstancePool
from bookshelf_env.render import HumanWindow, render_scene
from bookshelf_env.rewards import (
    DENSE_LENGTH_PX,
    FAILURE_REWARD,
    IMPROVEMENT_FAILURE_REWARD,
    IMPROVEMENT_SCALE_PX2,
    REWARD_MODES,
    dense_reward,
    improvement_reward,
    invalid_action_reward,
    sparse_reward,
    violation_score,
)
from bookshelf_env.verify import Tolerances, Verdict, displacement_cost, verify

__all__ = [  # the names this module has always offered, wherever they live now
    "ACTION_MODES",
    "DENSE_LENGTH_PX",
    "FAILURE_REWARD",
    "IMPROVEMENT_FAILURE_REWARD",
    "IMPROVEMENT_SCALE_PX2",
    "RESIDUAL_SCALE",
    "REWARD_MODES",
    "BookPlaceEnv",
    "DeltaScale",
    "action_to_placement",
    "dense_reward",
    "improvement_reward",
    "placement_to_action",
    "violation_score",
]

# A base placement from an instance: a callable, or an object whose solve(instance) returns a
# placement or a record with a ``placement`` attribute (a SolveResult); None when it finds none.
BasePolicy = Callable[[Instance], Any] | Any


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
      in the middle of the widest free gap that fits it with 1 px to spare on each side
      (``bookshelf_env.gap.gap_placement``); with no such gap, on the floor at the shelf's centre
      (x = 0), upright, or lying if it is taller than the shelf. The zero action is exactly that
      placement (it verifies on about 44 % of generated instances).
    * ``action_mode="residual"``: a displacement from the *base placement* of the instance:
      placement = base + action × scale, with scale ``RESIDUAL_SCALE`` = (2 px, 0.5 px, 0.02 rad)
      per action unit. The base is the constructive placement
      (``bookshelf_env.gap.constructive_placement``: the gap placement, else every book upright side
      by side), which verifies on every generated instance, so the zero action succeeds from the
      first step and an agent learns to lower the cost; or the placement of ``base_policy``. Each
      θ is then clipped to [-π/2, π/2], the absolute mode's range: a stored book lying at θ ≈ π/2
      turned any further would be upside down by the verifier's rule (cos θ < 0), though the same
      rectangle. The base is observed (see Observation Space) and is
      ``env.unwrapped.base_placement``.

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

    With ``action_mode="residual"`` the observation is ``Box((5N+2 + 3(N+1),), float32)``: Θ as
    above, then the base placement, row by row (x [px] in [-W_s/2, W_s/2], y [px] in [0, H_s], θ
    [rad] in [-π/2, π/2]; a base policy's placement outside those ranges is clipped to them in
    the observation only). The shelf (176 × 110 px for N = 3) is fixed by the config, not
    observed. The entries are in px and rad, of order 100: learners want them rescaled, e.g.
    ``gymnasium.wrappers.RescaleObservation(env, -1.0, 1.0)``.

    ## Rewards
    Success is the verifier's verdict (``env.unwrapped.last_verdict.success``, also
    ``info["success"]`` and ``info["is_success"]``) in every mode. Cost is the squared
    displacement of the stored books' centres in px² (``info["cost"]``).

    * ``reward_mode="sparse"`` (default, the paper's): a successful placement earns
      ``-cost / (N (W_s² + H_s²))`` in [-1, 0]. A failed one earns ``FAILURE_REWARD`` (-2), as does
      a non-finite action.
    * ``reward_mode="dense"``: a success earns the same as in sparse mode. A failure earns
      ``-1 - S / (1 + S)`` in (-2, -1), where ``S = Σ_v a_v / u_v`` sums the verdict's violation
      amounts, each over its unit u: 50 px for ``overlap``, ``outside_shelf``, ``not_on_floor``
      and ``moved_by_physics``, 1 rad for ``turned_by_physics``, 1 for ``fell_off_floor`` (amount
      1) and ``-cos θ`` for ``upside_down``. Any success is therefore better than any failure, and
      a smaller violation earns more. The stability test runs only when the geometry passes, so a
      geometric failure is scored by its geometric violations alone. A non-finite action earns -2.
      The range of both modes is [-2, 0].
    * ``reward_mode="improvement"`` (made for the residual mode; any action mode): the cost saved
      against the base placement, ``max((base_cost - cost) / 1000 px², -2)`` on success
      (``IMPROVEMENT_SCALE_PX2``); ``IMPROVEMENT_FAILURE_REWARD`` (-3) on failure and for a
      non-finite action. The zero residual action earns 0; every 100 px² saved earns 0.1; any
      success beats any failure. ``info["base_cost"]`` is the base's cost.

    ## Starting State
    A fresh instance from ``sample_instance(self.np_random, generator_config)``; with
    ``instance_pool``, an entry of the pool drawn uniformly with ``self.np_random``; or the
    instance passed as ``options={"instance": Instance | dict}`` (the only reset option).
    ``reset(seed=s)`` gives the instance of seed s, ``sample_instance(np.random.default_rng(s),
    generator_config)``, with or without a pool (from the pool when it holds s). The instance is
    ``env.unwrapped.instance``; the reset's ``info`` is empty.

    ## Episode End
    Every episode is one step: ``terminated=True``, ``truncated=False``. The spec has no
    ``max_episode_steps``: Gymnasium's ``TimeLimit`` of 1 would also set ``truncated=True`` on the
    one step, which check_env and dataset tools read as a cut-short episode.

    The step's ``info`` holds numbers and arrays only, the same keys on every step (vector envs
    stack them): ``success`` and ``is_success`` (bool, the verdict's success; False for a
    non-finite action), ``cost`` (float, px²; NaN when not judged), ``clipped`` (bool),
    ``invalid_action`` (bool: the action had NaN or infinite entries and was not judged),
    ``placement`` ((N+1, 3) float64; NaN when not judged) and, with a base (residual action or
    improvement reward), ``base_cost`` (float, px²) and ``base_fallback`` (bool: the base policy
    found no placement and the constructive one stood in). The ``Verdict`` is
    ``env.unwrapped.last_verdict`` (None for a non-finite action).

    ## Arguments
    ``gym.make("BookPlace-v0", n_books=3, generator_config=None, tolerances=None,
    render_mode=None, reward_mode="sparse", action_mode="absolute", delta_scale=None,
    instance_pool=None, base_policy=None)``:

    * ``render_mode="rgb_array"`` draws the scene, marking each violation the verdict names
      (``bookshelf_env.render.VIOLATION_COLOURS``: overlaps red, books moved by physics magenta,
      ...). ``render_mode="human"`` shows the same picture in a pygame window at every reset and
      step (the ``human`` extra; headless: ``SDL_VIDEODRIVER=dummy``).
    * ``reward_mode``: ``"sparse"``, ``"dense"`` or ``"improvement"`` (see Rewards).
    * ``action_mode``: ``"absolute"``, ``"delta"`` or ``"residual"`` (see Action Space).
    * ``delta_scale``: px, px, rad per action unit of the delta and residual modes: a
      ``DeltaScale``, a sequence ``(x_px, y_px, theta_rad)`` or a dict of those keys; None is the
      mode's default (``DeltaScale()``, ``RESIDUAL_SCALE``). An error with ``"absolute"``.
    * ``tolerances``: the verifier's ``Tolerances``, a dict of its fields, or a preset's name
      (``"v0"``, ``"v1"``: the verifier's ties settled, issue 14); None is ``"v0"``.
    * ``generator_config``: a ``GeneratorConfig`` or a dict of its fields (nested dicts for
      ``shelf`` and ``physics``, lists for the ranges); its ``n_books`` must equal ``n_books``.
    * ``instance_pool``: instances generated once, so a reset is a lookup: an ``InstancePool``, the
      path of one saved with ``InstancePool.save``, an int K (seeds 0..K-1, generated here) or a
      sequence of seeds. Its N, shelf and generator config must be this env's. In a vector env,
      pass one pool object or a path: an int makes every copy generate its own.
    * ``base_policy`` (residual action or improvement reward only): what gives the base
      placement. None or ``"constructive"``: the constructive placement. Otherwise a callable
      ``instance -> placement`` or an object with ``solve(instance)`` returning a placement or a
      record with ``.placement`` (a ``SolverPolicy``: build a registered policy by name in the
      application layer, ``bookplace.policies.base_placement.base_policy("knn_exact", data=...)``;
      the world never imports it). Where it finds no placement, the constructive one stands in
      (``info["base_fallback"]``).
      With a pool, each entry's base is computed once and kept.

    Vector envs: the default autoreset of ``gym.make_vec`` (next step) spends every other step on
    a reset that pays 0.0 and is not an episode. Use ``gym.make_vec("BookPlaceVec-v0", n,
    **env_kwargs)`` or ``bookshelf_env.make_vec_env(n, **env_kwargs)``, which reset on the same
    step, or pass ``vector_kwargs={"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}`` with
    ``vectorization_mode="sync"`` or ``"async"`` to ``gym.make_vec("BookPlace-v0", ...)``.

    ## Version History
    * v0, issue 27 (defaults unchanged: the same instances, placements, verdicts and rewards):
      ``action_mode="residual"``, ``reward_mode="improvement"``, ``base_policy`` and
      ``instance_pool`` added; ``info["is_success"]`` beside ``info["success"]``; kwargs accept
      plain tuples and dicts. For existing users: ``info`` no longer carries the ``Instance`` and
      the ``Verdict`` (vector envs stacked them as object arrays): read
      ``env.unwrapped.instance`` after reset and ``env.unwrapped.last_verdict`` after step
      (``info["cost"]`` and ``info["success"]`` hold the numbers); ``info["invalid_action"]`` is
      a bool (it was a message) and ``info["placement"]`` is always present. The id
      ``BookPlace-v1`` is retired: it is ``gym.make("BookPlace-v0", tolerances="v1")``
      (``gym.make_vec("BookPlaceVec-v0", n, tolerances="v1")``), so that Gymnasium no longer calls
      the documented default "out of date".
    * v1 (issue 14; now ``tolerances="v1"``): v0 with the verifier's ties settled
      (``Tolerances.v1()``): a book within ε_θ = 0.05 of upright or lying may move by what falling
      flat takes (δ + tilt·√(W² + H²)/2 + 1 px) instead of 3 px, and a lowest vertex may sit
      δ + 1e-3 px above the floor. Of 2582 verdicts measured (solver placements and
      before-scenes) it changes 15, all fail → pass ties (BENCHMARKS.md, "The verifier's ties
      (issue 14)"). Generator, physics, rewards and actions are v0's.
    * v0: the paper's generator and settings, verify tolerances as in ``Tolerances()``; the
      sparse reward and absolute action are the defaults; the dense reward and the delta action
      are named options that leave the default behaviour unchanged; ``render_mode="human"``
      only shows what ``"rgb_array"`` draws.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 2}

    def __init__(
        self,
        n_books: int = 3,
        generator_config: GeneratorConfig | dict | None = None,
        tolerances: Tolerances | str | dict | None = None,
        render_mode: str | None = None,
        reward_mode: str = "sparse",
        action_mode: str = "absolute",
        delta_scale: DeltaScale | Sequence[float] | dict | None = None,
        instance_pool: InstancePool | str | os.PathLike | int | Sequence[int] | None = None,
        base_policy: BasePolicy | str | None = None,
    ) -> None:
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {REWARD_MODES}, got {reward_mode!r}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {action_mode!r}")
        if delta_scale is not None and action_mode == "absolute":
            raise ValueError(
                "delta_scale applies to action_mode='delta' or 'residual' only, got action_mode='absolute'"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None, 'rgb_array' or 'human', got {render_mode!r}")
        self.n_books = n_books
        self.generator_config = as_generator_config(generator_config, n_books)
        self.tolerances = as_tolerances(tolerances)
        self.render_mode = render_mode
        self.reward_mode = reward_mode
        self.action_mode = action_mode
        default_scale = RESIDUAL_SCALE if action_mode == "residual" else DeltaScale()
        self.delta_scale = default_scale if delta_scale is None else as_delta_scale(delta_scale)
        self.uses_base = action_mode == "residual" or reward_mode == "improvement"
        self._base_fn = self._base_callable(base_policy)
        self.shelf = self.generator_config.resolved_shelf
        gc = self.generator_config
        (w_lo, w_hi), (h_lo, h_hi) = gc.width_range, gc.height_range
        half_w, half_pi = self.shelf.width / 2, np.pi / 2
        book_lo = [-half_w, 0.0, -half_pi, h_lo, w_lo]
        book_hi = [half_w, self.shelf.height, half_pi, h_hi, w_hi]
        low = book_lo * n_books + [h_lo, w_lo]
        high = book_hi * n_books + [h_hi, w_hi]
        self._theta_size = len(low)
        if action_mode == "residual":
            low += [-half_w, 0.0, -half_pi] * (n_books + 1)
            high += [half_w, self.shelf.height, half_pi] * (n_books + 1)
        self.observation_space = spaces.Box(np.array(low, np.float32), np.array(high, np.float32))
        self.action_space = spaces.Box(-1.0, 1.0, (3 * (n_books + 1),), dtype=np.float32)
        self.pool = self._pool(instance_pool)
        self.instance: Instance | None = None
        self._placement: np.ndarray | None = None
        self._verdict: Verdict | None = None
        self._done = True
        self._default: np.ndarray | None = None
        self._base: np.ndarray | None = None
        self._base_cost = float("nan")
        self._base_fallback = False
        self._base_cache: dict[int, tuple[np.ndarray, float, bool]] = {}
        self._obs = np.zeros(self.observation_space.shape, np.float32)
        self._window = HumanWindow(fps=self.metadata["render_fps"]) if render_mode == "human" else None

    # ---- construction helpers ----

    def _base_callable(self, base_policy: Any) -> Callable[[Instance], Any] | None:
        """None for the constructive placement, else a callable instance -> placement-like."""
        if base_policy is not None and not self.uses_base:
            raise ValueError(
                "base_policy applies to action_mode='residual' or reward_mode='improvement' only, got "
                f"action_mode={self.action_mode!r}, reward_mode={self.reward_mode!r}"
            )
        if base_policy is None or base_policy == "constructive":
            return None
        if isinstance(base_policy, str):
            raise ValueError(
                f"base_policy={base_policy!r}: the env knows only 'constructive' by name; build a "
                "registered policy in the application layer "
                "(bookplace.policies.base_placement.base_policy(name, data=...)) and pass the object"
            )
        if callable(getattr(base_policy, "solve", None)):
            return base_policy.solve
        if callable(base_policy):
            return base_policy
        raise TypeError(
            "base_policy must be None, 'constructive', a callable instance -> placement or an object with "
            f"solve(instance), got {type(base_policy).__name__}"
        )

    def _pool(self, value: Any) -> InstancePool | None:
        if value is None:
            return None
        if isinstance(value, InstancePool):
            pool, source = value, "(an InstancePool)"
        elif isinstance(value, str | os.PathLike):
            pool, source = InstancePool.load(value), repr(str(value))
        elif isinstance(value, int | np.integer) and not isinstance(value, bool):
            if value < 1:
                raise ValueError(f"instance_pool as an int is a number of seeds >= 1, got {value}")
            pool, source = (
                InstancePool.generate(range(int(value)), self.generator_config),
                f"of {value} seeds",
            )
        elif isinstance(value, Sequence) and all(
            isinstance(s, int | np.integer) and not isinstance(s, bool) for s in value
        ):
            pool, source = InstancePool.generate(value, self.generator_config), "of the given seeds"
        else:
            raise TypeError(
                "instance_pool must be None, an InstancePool, a path to a saved pool, an int (seeds "
                f"0..K-1) or a sequence of int seeds, got {type(value).__name__}"
            )
        pool.check_fits(self.n_books, self.generator_config, source)
        box = self.observation_space
        lo, hi = box.low[: self._theta_size], box.high[: self._theta_size]
        outside = np.flatnonzero(~np.all((pool.thetas >= lo) & (pool.thetas <= hi), axis=1))
        if outside.size:
            raise ValueError(
                f"instance_pool {source}: the Θ of seed {int(pool.seeds[outside[0]])} lies outside the "
                "observation space"
            )
        return pool

    # ---- placements ----

    @property
    def last_verdict(self) -> Verdict | None:
        """The last step's ``Verdict`` (None before a step, or for a non-finite action)."""
        return self._verdict

    @property
    def last_placement(self) -> np.ndarray | None:
        """The last step's (N+1, 3) placement (None before a step, or for a non-finite action)."""
        return None if self._placement is None else self._placement.copy()

    @property
    def base_placement(self) -> np.ndarray | None:
        """The episode's base placement, a copy (None when the env uses no base, or before reset)."""
        return None if self._base is None else self._base.copy()

    def to_placement(self, action: np.ndarray) -> np.ndarray:
        """The (N+1, 3) placement a (clipped) action stands for in this env's action mode."""
        if self.instance is None:
            raise RuntimeError("call reset() first: the placement depends on the instance")
        if self.action_mode == "absolute":
            return action_to_placement(action, self.shelf, self.n_books)
        a = np.asarray(action, dtype=float).reshape(-1, 3)
        if self.action_mode == "delta":
            return self._default + a * self.delta_scale.as_array()
        placement = self._base + a * self.delta_scale.as_array()
        # a book lying at θ ≈ π/2 turned any further is upside down by the verifier's rule (cos θ < 0)
        placement[:, 2] = np.clip(placement[:, 2], -np.pi / 2, np.pi / 2)
        return placement

    def default_placement(self) -> np.ndarray:
        """The zero action's placement in delta mode (see Action Space); a copy."""
        if self.instance is None:
            raise RuntimeError("call reset() first: the default placement depends on the instance")
        return default_placement(self.instance)

    def _compute_base(self, instance: Instance) -> tuple[np.ndarray, float, bool]:
        """(base placement, its cost, whether the constructive placement stood in)."""
        placement = None
        if self._base_fn is not None:
            out = self._base_fn(instance)
            placement = getattr(out, "placement", out)
        fallback = self._base_fn is not None and placement is None
        if placement is None:
            placement = constructive_placement(instance)
        if placement is None:  # no arrangement fits: only for hand-made instances
            placement, fallback = default_placement(instance), True
        base = np.array(placement, dtype=float)
        if base.shape != (self.n_books + 1, 3) or not np.all(np.isfinite(base)):
            raise ValueError(
                f"base_policy gave a placement of shape {base.shape} with non-finite entries or of the "
                f"wrong shape; a placement for N = {self.n_books} is a finite ({self.n_books + 1}, 3) array"
            )
        base.setflags(write=False)
        return base, displacement_cost(instance, base), fallback

    # ---- the episode ----

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``options`` accepts only ``"instance"`` (an Instance or its dict)."""
        if seed is not None and (
            not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0
        ):
            raise ValueError(f"reset's seed must be None or an int >= 0, got {seed!r}")
        seed = None if seed is None else int(seed)  # a numpy integer too (gymnasium takes Python ints only)
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = set(options) - {"instance"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; accepted: ['instance']")
        row: int | None = None
        if "instance" in options:
            instance = self._given_instance(options["instance"])
        elif self.pool is not None and seed is None:
            row = int(self.np_random.integers(len(self.pool)))
        elif self.pool is not None:
            row = self.pool.row_of(seed)
        if row is not None:
            instance = self.pool.instances[row]
            theta = self.pool.thetas[row].copy()
        else:
            if "instance" not in options:
                instance = sample_instance(self.np_random, self.generator_config)
            theta = instance.theta.astype(np.float32)
            if not self.observation_space.contains(self._observation(theta, None)):
                raise ValueError(f"the instance's Θ {theta.tolist()} lies outside the observation space")
        self.instance, self._placement, self._verdict, self._done = instance, None, None, False
        self._default = default_placement(instance) if self.action_mode == "delta" else None
        if self.uses_base:
            cached = self._base_cache.get(row) if row is not None else None
            if cached is None:
                cached = self._compute_base(instance)
                if row is not None:
                    self._base_cache[row] = cached
            self._base, self._base_cost, self._base_fallback = cached
        self._obs = self._observation(theta, self._base)
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), {}

    def _given_instance(self, instance: Any) -> Instance:
        if isinstance(instance, dict):
            instance = Instance.from_dict(instance)
        if not isinstance(instance, Instance):
            raise TypeError(f"options['instance'] must be an Instance or its dict, got {type(instance)!r}")
        if instance.n_books != self.n_books or instance.shelf != self.shelf:
            raise ValueError(
                f"the instance has N = {instance.n_books} on a {instance.shelf} shelf; this env "
                f"has N = {self.n_books} on {self.shelf}"
            )
        return instance

    def _observation(self, theta: np.ndarray, base: np.ndarray | None) -> np.ndarray:
        if self.action_mode != "residual":
            return theta
        box = self.observation_space
        if base is None:  # checking Θ alone, before the base exists
            return np.concatenate([theta, box.low[self._theta_size :]])
        seen = np.clip(base.ravel(), box.low[self._theta_size :], box.high[self._theta_size :])
        return np.concatenate([theta, seen.astype(np.float32)])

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
        obs = self._obs.copy()  # a new array each time (check_env refuses a returned array reused)
        info: dict[str, Any] = {
            "success": False,
            "is_success": False,
            "cost": float("nan"),
            "clipped": False,
            "invalid_action": False,
            "placement": np.full((self.n_books + 1, 3), np.nan),
        }
        if self.uses_base:
            info.update(base_cost=self._base_cost, base_fallback=self._base_fallback)
        if not np.all(np.isfinite(a)):
            info["invalid_action"] = True
            return obs, float(invalid_action_reward(self.reward_mode)), True, False, info
        clipped = np.clip(a, -1.0, 1.0)
        info["clipped"] = bool(np.any(clipped != a))
        placement = self.to_placement(clipped)
        # a rendered infeasible placement still shows where physics moves the books (magenta rings)
        physics = "always" if self.render_mode is not None else "if_feasible"
        verdict = verify(self.instance, placement, self.tolerances, physics=physics)
        self._placement, self._verdict = placement, verdict
        success = bool(verdict.success)
        info.update(success=success, is_success=success, cost=float(verdict.cost), placement=placement.copy())
        scale = self.n_books * (self.shelf.width**2 + self.shelf.height**2)
        if self.reward_mode == "dense":
            reward = dense_reward(verdict, scale)
        elif self.reward_mode == "improvement":
            reward = improvement_reward(verdict, self._base_cost)
        else:
            reward = sparse_reward(verdict, scale)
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
