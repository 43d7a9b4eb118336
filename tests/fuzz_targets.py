"""Fuzz targets (issue 16, item 6): hypothesis-drawn inputs for every public entry point.

Each target is a function of one drawn case that returns normally (the input was accepted) or
raises. A case may raise only the target's documented exception types, and the message must name
the field or argument at fault (one of the target's ``names``); anything else is a failure. The
worker runs N cases of one target in one process, so that an interpreter abort (pymunk's C library
calling abort()) kills only the worker: the pytest side (``tests/test_fuzz.py``) sees a negative
return code and says which target aborted.

    python -m tests.fuzz_targets TARGET N SEED      # one JSON line of counts on stdout

The JSON line: ``{"target", "cases", "accepted", "refused": {type: count}, "failures": [...],
"seconds"}``; the exit code is 0 with no failures, 1 otherwise.

Documented types per target:

- ``from_theta``: ValueError (Θ's length, a size or pose out of range, a non-numeric Θ).
- ``from_dict``: ValueError (a missing, malformed or out-of-range field).
- ``verify``: ValueError (the placement's shape or values, the physics mode).
- ``env``: ValueError, TypeError (``options["instance"]`` of the wrong type).
- ``generator``: ValueError, TypeError, GenerationError (no draw accepted within max_attempts).
- ``evaluate_cli`` and ``train_cli``: exit 0, or exit 2 with no traceback and a last stderr line
  naming the flag (argparse's own usage errors name it too).
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
import traceback
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]

# Floats that found aborts before (a 2 px book, 1e308) and the edges of the valid ranges.
_SPECIAL = [2.0, 1e308, -1e308, 10.0, 1000.0, 9.999, 1000.001, 1e4, 1e4 + 1, 0.0, -0.0, 5e-324, 1e-300]
ANY_FLOAT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(_SPECIAL + [math.nan, math.inf, -math.inf]),
    st.floats(-1e5, 1e5),
)
BOOK_SIZE = st.one_of(st.floats(10.0, 1000.0), ANY_FLOAT)
JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**400), 10**400),
    st.text(max_size=5),
    st.lists(st.floats(), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    ANY_FLOAT,
)


@dataclass(frozen=True)
class Target:
    name: str
    strategy: st.SearchStrategy
    run: Callable[[Any], None]
    documented: tuple[type[BaseException], ...]
    names: tuple[str, ...]  # an error message must contain one of these
    # Known failures outside bookshelf_env: (substring of the traceback, reason), counted apart.
    known: tuple[tuple[str, str], ...] = ()


_CACHE: dict[str, Any] = {}


def _instance():
    """A valid generated N = 3 instance (with its before-scene)."""
    if "instance" not in _CACHE:
        from bookshelf_env import sample_instance

        _CACHE["instance"] = sample_instance(np.random.default_rng(0))
    return _CACHE["instance"]


# ---------------------------------------------------------------- (1) Instance.from_theta


@st.composite
def theta_cases(draw):
    kind = draw(st.sampled_from(["mutated", "random", "junk", "shape"]))
    shelf = draw(
        st.one_of(
            st.none(), st.tuples(ANY_FLOAT, ANY_FLOAT), st.tuples(st.floats(10, 1e4), st.floats(10, 1e4))
        )
    )
    if kind == "mutated":
        theta = _instance().theta.tolist()
        for _ in range(draw(st.integers(0, 3))):
            theta[draw(st.integers(0, len(theta) - 1))] = draw(ANY_FLOAT)
    elif kind == "random":
        theta = draw(st.lists(st.one_of(BOOK_SIZE, ANY_FLOAT), min_size=0, max_size=30))
    elif kind == "junk":
        theta = draw(st.one_of(JUNK, st.lists(JUNK, max_size=8)))
    else:
        theta = np.full(draw(st.sampled_from([(17, 1), (1, 17), (0,), (2, 7), (3, 4, 5)])), 20.0).tolist()
    return theta, shelf


def run_from_theta(case) -> None:
    from bookshelf_env import Instance, Shelf

    theta, shelf = case
    inst = Instance.from_theta(theta, None if shelf is None else Shelf(*shelf))
    assert Instance.from_theta(inst.theta, inst.shelf).theta.tolist() == inst.theta.tolist()


# ---------------------------------------------------------------- (2) Instance.from_dict


def _paths(obj, prefix=()):
    """Every key/index path into a nested dict/list."""
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


@st.composite
def dict_cases(draw):
    import copy

    data = copy.deepcopy(_instance().to_dict())
    if draw(st.integers(0, 9)) == 0:
        return draw(JUNK)
    for _ in range(draw(st.integers(0, 4))):
        paths = [p for p in _paths(data) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        op = draw(st.sampled_from(["delete", "set", "set", "float", "retype"]))
        if op == "delete":
            del parent[path[-1]]
        elif op == "float":
            parent[path[-1]] = draw(ANY_FLOAT)
        elif op == "retype":
            v = parent[path[-1]]
            parent[path[-1]] = draw(st.sampled_from([str(v), [v], {"v": v}, None]))
        else:
            parent[path[-1]] = draw(JUNK)
    return data


def run_from_dict(data) -> None:
    from bookshelf_env import Instance

    inst = Instance.from_dict(data)
    assert Instance.from_dict(inst.to_dict()) == inst


FIELD_NAMES = (
    "shelf",
    "stored",
    "in_hand",
    "before_placement",
    "width",
    "height",
    "theta",
    "Book.",
    "Shelf.",
)

# ---------------------------------------------------------------- (3) verify


@st.composite
def placement_cases(draw):
    inst = _instance()
    kind = draw(st.sampled_from(["near", "near", "random", "shape", "junk"]))
    if kind == "near":
        p = inst.before_placement.copy()
        p += draw(st.lists(st.floats(-30, 30), min_size=12, max_size=12).map(lambda v: np.reshape(v, (4, 3))))
        for _ in range(draw(st.integers(0, 2))):
            p[draw(st.integers(0, 3)), draw(st.integers(0, 2))] = draw(ANY_FLOAT)
        placement = p
    elif kind == "random":
        placement = np.reshape(draw(st.lists(ANY_FLOAT, min_size=12, max_size=12)), (4, 3))
    elif kind == "shape":
        shape = draw(st.sampled_from([(3, 3), (5, 3), (4, 2), (12,), (4, 3, 1), (0, 3), ()]))
        placement = np.full(shape, 1.0)
    else:
        placement = draw(st.one_of(JUNK, st.lists(st.lists(JUNK, max_size=4), max_size=5)))
    physics = draw(st.sampled_from(["if_feasible", "if_feasible", "always", "never", None]))
    return placement, physics


def run_verify(case) -> None:
    from bookshelf_env import verify

    placement, physics = case
    verdict = verify(_instance(), placement, physics=physics)
    assert isinstance(verdict.success, bool)


# ---------------------------------------------------------------- (4) env reset / step

TOLERANCE_FIELDS = ("overlap_px", "outside_px", "floor_gap_px", "upright_cos", "max_displacement_px",
                    "max_rotation_rad", "settle_time")  # fmt: skip


@st.composite
def env_cases(draw):
    kwargs: dict[str, Any] = {}
    if draw(st.booleans()):
        kwargs["n_books"] = draw(st.one_of(st.integers(-1, 9), st.sampled_from([3.0, "3", None, True])))
    if draw(st.integers(0, 3)) == 0:
        n = draw(st.one_of(st.integers(0, 9), st.just(kwargs.get("n_books", 3))))
        kwargs["generator_config"] = ("GeneratorConfig", n)
    if draw(st.integers(0, 3)) == 0:
        tol = {}
        for name in draw(st.lists(st.sampled_from(TOLERANCE_FIELDS), max_size=3, unique=True)):
            tol[name] = draw(st.one_of(ANY_FLOAT, st.floats(0, 5)))
        kwargs["tolerances"] = tol
    if draw(st.integers(0, 4)) == 0:
        kwargs["render_mode"] = draw(st.sampled_from(["rgb_array", "human", 3, None]))
    reset_seed = draw(st.one_of(st.none(), st.integers(0, 2**32), st.integers(-(2**70), 2**70), st.just("1")))
    opt = draw(st.sampled_from(["none", "none", "instance", "dict", "mutated", "junk", "unknown"]))
    options: Any
    if opt == "none":
        options = draw(st.sampled_from([None, {}]))
    elif opt == "instance":
        options = {"instance": "INSTANCE"}
    elif opt == "dict":
        options = {"instance": _instance().to_dict()}
    elif opt == "mutated":
        options = {"instance": draw(dict_cases())}
    elif opt == "junk":
        options = {"instance": draw(JUNK)}
    else:
        options = {draw(st.text(max_size=5)): 1}
    akind = draw(st.sampled_from(["box", "wide", "shape", "junk"]))
    if akind == "box":
        action = draw(st.lists(st.floats(-1, 1), min_size=12, max_size=12))
    elif akind == "wide":
        action = draw(st.lists(ANY_FLOAT, min_size=12, max_size=12))
    elif akind == "shape":
        action = np.zeros(draw(st.sampled_from([(11,), (13,), (4, 3), (), (0,), (24,), (6,)]))).tolist()
    else:
        action = draw(st.one_of(JUNK, st.lists(JUNK, min_size=12, max_size=12)))
    return kwargs, reset_seed, options, action


def run_env(case) -> None:
    import gymnasium as gym

    import bookshelf_env  # noqa: F401  (registers BookPlace-v0)
    from bookshelf_env import GeneratorConfig, Tolerances

    kwargs, reset_seed, options, action = case
    kwargs = dict(kwargs)
    if "generator_config" in kwargs:
        kwargs["generator_config"] = GeneratorConfig(n_books=kwargs["generator_config"][1])
    if "tolerances" in kwargs:
        kwargs["tolerances"] = Tolerances(**kwargs["tolerances"])
    if options and options.get("instance") == "INSTANCE":
        options = {"instance": _instance()}
    env = gym.make("BookPlace-v0", disable_env_checker=True, **kwargs)
    env.reset(seed=reset_seed, options=options)
    env.step(action)
    if env.unwrapped.render_mode is not None:
        env.render()


KNOWN_ENV = (
    ("no attribute 'endswith'", "gym.make calls render_mode.endswith before the env can refuse a non-str"),
    ("pygame is not installed", "gym.make wraps render_mode='human' in HumanRendering, which needs pygame"),
)
ENV_NAMES = FIELD_NAMES + ("n_books", "generator_config", "GeneratorConfig", "Tolerances.", "render_mode",
                           "option", "instance", "action", "seed")  # fmt: skip

# ---------------------------------------------------------------- (5) GeneratorConfig + sample_instance

CONFIG_FIELDS = {
    "n_books": st.one_of(st.integers(-1, 9), st.sampled_from([3.0, "3", None])),
    "width_range": st.one_of(
        st.tuples(st.integers(0, 60), st.integers(0, 60)),
        st.tuples(ANY_FLOAT, ANY_FLOAT),
        st.sampled_from([(10,), "ab", None, (10, 20, 30)]),
    ),  # fmt: skip
    "height_range": st.one_of(
        st.tuples(st.integers(0, 150), st.integers(0, 150)), st.tuples(ANY_FLOAT, ANY_FLOAT)
    ),
    "max_tilt": st.one_of(st.floats(0, 4), ANY_FLOAT),
    "y_jitter": st.one_of(st.integers(-5, 40), st.sampled_from([2.5, "1", None, 10**30])),
    "max_removed_tilt": st.one_of(st.floats(0, 2), ANY_FLOAT),
    "straight_tilt": st.one_of(st.floats(0, 1), ANY_FLOAT),
    "straight_accept_probability": st.one_of(st.floats(0, 1), ANY_FLOAT),
    "settle_time": st.one_of(st.floats(0, 5), st.sampled_from([0.0, -1.0, math.nan, math.inf, 1e-9])),
    "ke_threshold": st.one_of(st.floats(0, 1), ANY_FLOAT),
    "rest_frames": st.one_of(st.integers(-2, 10), st.sampled_from([1.5, None, "3"])),
    "inside_tolerance": st.one_of(st.floats(0, 5), ANY_FLOAT),
    "max_attempts": st.one_of(st.integers(-1, 3), st.sampled_from([1.5, None, "2"])),
    "shelf": st.one_of(
        st.none(), st.tuples(st.floats(10, 1e4), st.floats(10, 1e4)), st.tuples(ANY_FLOAT, ANY_FLOAT)
    ),
}


@st.composite
def generator_cases(draw):
    names = draw(st.lists(st.sampled_from(sorted(CONFIG_FIELDS)), max_size=4, unique=True))
    kwargs = {name: draw(CONFIG_FIELDS[name]) for name in names}
    kwargs.setdefault("max_attempts", draw(st.integers(1, 3)))  # keeps a case's time bounded
    return kwargs, draw(st.integers(0, 2**32))


def run_generator(case) -> None:
    from bookshelf_env import GeneratorConfig, Shelf, sample_instance

    kwargs, rng_seed = case
    kwargs = dict(kwargs)
    if isinstance(kwargs.get("shelf"), tuple):
        kwargs["shelf"] = Shelf(*kwargs["shelf"])
    sample_instance(np.random.default_rng(rng_seed), GeneratorConfig(**kwargs))


GENERATOR_NAMES = (
    "GeneratorConfig",
    "Shelf.",
    "shelf",
    "max_attempts",
    "no acceptable instance",
    *CONFIG_FIELDS,
)

# ---------------------------------------------------------------- (6) the CLIs


class CliFailure(Exception):
    """A CLI call that crashed, timed out or wrote a traceback."""


def _file_content(draw) -> str:
    rows = draw(st.lists(st.lists(st.one_of(BOOK_SIZE, ANY_FLOAT), min_size=0, max_size=18), max_size=3))
    if draw(st.booleans()):
        rows = [_instance().theta.tolist()] + rows
    return draw(st.sampled_from([json.dumps(rows), "{bad", "", json.dumps({"a": 1}), json.dumps(rows[:1])]))


@st.composite
def evaluate_cases(draw):
    flags = {
        "--n-test": st.sampled_from(
            ["-5", "0", "1", "2", "x", "1.5", ""]
        ),  # a huge valid --n-test is a long run, not a bug
        "--n-books": st.sampled_from(["0", "1", "2", "3", "8", "9", "-1", "x", "3.0"]),
        "--seed": st.sampled_from(["0", "5", "-1", "-1000000", "x", "99999999999999999999"]),
        "--jobs": st.sampled_from(["0", "1", "-1", "x"]),
        "--pictures": st.sampled_from(["-1", "0", "1", "x"]),
        "--methods": st.sampled_from(["constructive", "nope", "", "constructive constructive"]),
        "--sizes": st.sampled_from(["0", "-1", "10", "x"]),
        "--mpcc-strategy": st.sampled_from(["", "ipopt", "bogus"]),
        "--theta-file": st.just("THETA"),
        "--quick": st.just(None),
    }
    chosen = draw(st.lists(st.sampled_from(sorted(flags)), min_size=1, max_size=4, unique=True))
    argv = {flag: draw(flags[flag]) for flag in chosen}
    if "--quick" in argv and "--n-test" not in argv:
        argv["--n-test"] = "1"  # --quick alone would run 20 instances of every quick method
    if "--quick" in argv:
        argv["--methods"] = argv.get("--methods", "constructive")
    argv.setdefault("--methods", "constructive")
    argv.setdefault("--n-test", "1")
    suffix = draw(st.sampled_from([".json", ".json", ".csv", ".npy", ".txt"]))
    return argv, _file_content(draw), suffix


@st.composite
def train_cases(draw):
    command = draw(st.sampled_from(["generate", "generate", "fit", "export-minari", "nope"]))
    if command == "generate":
        flags = {
            "--n": st.sampled_from(["-1", "0", "1", "x"]),
            "--n-books": st.sampled_from(["0", "1", "3", "9", "x"]),
            "--jobs": st.sampled_from(["0", "1", "x", "-2"]),
            "--seed-start": st.sampled_from(["-1", "0", "999999", "1000000", "x"]),
            "--label": st.sampled_from(["mpcc", "miqp", "foo", ""]),
            "--shard-size": st.sampled_from(["0", "1", "-1", "x"]),
            "--backend": st.sampled_from(["process", "foo"]),  # ray: too slow to start per case
            "--miqp-time-limit": st.sampled_from(["-1", "0", "0.5", "nan", "inf", "x"]),
            "--max-shards": st.sampled_from(["0", "1", "-1", "x"]),
        }
        base = {"--n": "1", "--miqp-time-limit": "0.5", "--no-progress": None, "--jobs": "1"}
    elif command == "fit":
        flags = {
            "--learner": st.sampled_from(["knn", "coco", "bc", "svm", ""]),
            "--data": st.sampled_from(["DATA", "MISSING"]),
            "--size": st.sampled_from(["0", "1", "-3", "x"]),
            "--target": st.sampled_from(["x", "binaries", "y"]),
            "--seed": st.sampled_from(["0", "-1", "x"]),
        }
        base = {"--data": "DATA"}
    elif command == "export-minari":
        flags = {
            "--dataset-id": st.one_of(st.sampled_from(["bad", "a/b-v0", "x-v1", ""]), st.text(max_size=8)),
            "--data": st.sampled_from(["DATA", "MISSING"]),
            "--n": st.sampled_from(["0", "1", "-1", "x"]),
            "--seed-start": st.sampled_from(["-1", "0", "x"]),
            "--size": st.sampled_from(["0", "1", "x"]),
        }
        base = {"--data": "DATA", "--data-path": "MINARI"}
    else:
        flags, base = {"--n": st.just("1")}, {}
    chosen = draw(st.lists(st.sampled_from(sorted(flags)), max_size=4, unique=True))
    argv = dict(base)
    argv.update({flag: draw(flags[flag]) for flag in chosen})
    return command, argv, _file_content(draw)


def _call(script: str, argv: list[str]) -> tuple[int, str]:
    """The script's ``main`` run in this process (the scripts only call it; tests/test_cli_errors.py
    runs the real ones): its exit code and stderr. An exception out of ``main`` is a traceback the
    user would see: it propagates as the finding."""
    import contextlib
    import io

    from bookplace.commands import evaluate, train

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = train.main(argv) if script == "train.py" else (evaluate.main(argv) or 0)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else 1
    if code not in (0, 2):
        raise CliFailure(f"{script} {argv}: exit {code}, stderr:\n{err.getvalue()[-3000:]}")
    return code, err.getvalue()


class CliRefused(ValueError):
    """Exit 2 (bad usage or input): the message is stderr's last line."""


def _flatten(argv: dict[str, str | None]) -> list[str]:
    return [x for flag, value in argv.items() for x in ([flag] if value is None else [flag, *value.split()])]


def _refused_or_accepted(code: int, stderr: str) -> None:
    if code == 2:
        lines = stderr.strip().splitlines()
        raise CliRefused(lines[-1] if lines else "")


def run_evaluate_cli(case) -> None:
    argv, content, suffix = case
    with tempfile.TemporaryDirectory() as d:
        theta = Path(d) / f"theta{suffix}"
        theta.write_text(content)
        argv = {k: (str(theta) if v == "THETA" else v) for k, v in argv.items()}
        argv["--out"] = str(Path(d) / "out")
        argv["--data-dir"] = str(Path(d) / "data")
        argv["--pictures"] = argv.get("--pictures", "0")
        _refused_or_accepted(*_call("evaluate.py", _flatten(argv)))


def run_train_cli(case) -> None:
    command, argv, content = case
    with tempfile.TemporaryDirectory() as d:
        data = Path(d) / "data"
        data.mkdir()
        (data / "meta.json").write_text(content)
        values = {"DATA": str(data), "MISSING": str(Path(d) / "missing"), "MINARI": str(Path(d) / "minari")}
        argv = {k: values.get(v, v) if v is not None else None for k, v in argv.items()}
        if command in ("generate", "fit"):
            argv["--out"] = str(Path(d) / "out")
        _refused_or_accepted(*_call("train.py", [command, *_flatten(argv)]))


CLI_NAMES = ("--", "argument", "invalid choice", "usage", "GenerationConfig", "meta.json", "spec",
             "dataset", "theta", "Θ", "line", "n_books", "label", "seed", "learner", "method",
             "cannot be read")  # fmt: skip


# ---------------------------------------------------------------- (7) physics, directly


@st.composite
def physics_cases(draw):
    n = draw(st.integers(0, 9))
    if draw(st.booleans()):  # a scene the simulator must run
        size = st.tuples(st.floats(10, 90), st.floats(10, 90))
        pose = st.tuples(st.floats(-80, 80), st.floats(0, 110), st.floats(-4, 4))
    else:
        size = st.tuples(BOOK_SIZE, BOOK_SIZE)
        pose = st.tuples(ANY_FLOAT, st.one_of(st.floats(0, 110), ANY_FLOAT), ANY_FLOAT)
    sizes = draw(st.lists(size, min_size=n, max_size=n))
    poses = draw(st.lists(pose, min_size=n, max_size=n))
    if draw(st.integers(0, 9)) == 0:  # a shape of another kind
        poses = draw(st.one_of(JUNK, st.lists(JUNK, max_size=3)))
    entry = draw(st.sampled_from(["report", "world", "settle"]))
    return sizes, poses, entry


def run_physics(case) -> None:
    from bookshelf_env import Shelf
    from bookshelf_env.physics import ShelfWorld, settle, stability_report

    sizes, poses, entry = case
    if entry == "report":
        report = stability_report(Shelf(), sizes, poses, duration=0.1)
        assert np.all(np.isfinite(report.displacement)) and np.all(np.isfinite(report.rotation))
    elif entry == "world":
        ShelfWorld(Shelf(), sizes, poses)
    else:
        settle(ShelfWorld(Shelf(), sizes, poses), max_time=0.1)


# ---------------------------------------------------------------- (8) solver leaves


def _solver(kind: str):
    key = f"solver:{kind}"
    if key not in _CACHE:
        from solvers.constructive import ConstructiveSolver
        from solvers.exact import ExactResolver
        from solvers.mpcc import MPCCSettings, MPCCSolver
        from solvers.pinned_qp import PinnedQP

        _CACHE[key] = {
            "constructive": ConstructiveSolver,
            "mpcc": lambda: MPCCSolver(MPCCSettings(max_iter=30)),
            "pinned_qp": PinnedQP,
            "exact": ExactResolver,
        }[kind]()
    return _CACHE[key]


@st.composite
def solver_cases(draw):
    kind = draw(st.sampled_from(["constructive", "mpcc", "pinned_qp", "exact"]))
    shape = draw(st.sampled_from(["right", "right", "wrong", "junk", "name"]))
    values = draw(st.sampled_from(["finite", "bits", "any"]))
    seed = draw(st.integers(0, 4))
    return kind, shape, values, seed, draw(st.integers(0, 2**31))


def run_solvers(case) -> None:
    from bookshelf_env import sample_instance
    from solvers.result import SolveResult

    kind, shape, values, seed, rng_seed = case
    solver = _solver(kind)
    inst = sample_instance(np.random.default_rng(seed))
    rng = np.random.default_rng(rng_seed)
    if kind == "pinned_qp":
        size = solver.binary_layout(inst).n_bits
    elif kind in ("mpcc", "exact"):
        size = solver.model_for(inst).layout.n_vars
    else:
        size = 3 * (inst.n_books + 1)
    if shape == "name":
        guess = str(rng.choice(["manual", "zero", "constructive", "theta", "nonsense", ""]))
    elif shape == "junk":
        guess = [None, {"x": 1}, "x" * 3, 3.5][rng_seed % 4]
    else:
        n = size if shape == "right" else size + int(rng.integers(1, 5)) * int(rng.choice([-1, 1]))
        if values == "bits":
            guess = rng.integers(0, 2, max(n, 0)).astype(float)
        elif values == "finite":
            guess = rng.normal(0, 50, max(n, 0))
        else:
            guess = rng.choice([np.nan, np.inf, 1e308, -1e308, 0.0, 1.0], max(n, 0))
        if kind == "constructive":
            guess = guess[: 3 * (inst.n_books + 1)].reshape(-1, 3) if guess.size >= 3 else guess
    result = solver.solve(inst, guess)
    assert isinstance(result, SolveResult)
    assert (result.placement is None) or np.all(np.isfinite(result.placement))


# ---------------------------------------------------------------- (9) the composition layer


@st.composite
def policy_cases(draw):
    from bookplace import available_policies

    name = draw(st.one_of(st.sampled_from(available_policies()), st.text(max_size=6)))
    n_books = draw(st.one_of(st.just(3), st.just(3), st.integers(-2, 10), JUNK))
    keys = st.sampled_from(["k", "rank_first", "mpcc_strategy", "time_limit", "bogus", "finish", "start"])
    values = st.one_of(st.integers(-3, 30), JUNK, st.sampled_from(["ipopt", "uno", "none"]))
    options = draw(st.one_of(st.just({}), st.just({}), st.dictionaries(keys, values, max_size=2)))
    model = draw(st.sampled_from(["paper", "physical", "wobbly", None, None]))
    obs = draw(st.sampled_from(["good", "nan", "short", "batch", "junk"]))
    return name, n_books, options, model, obs


def run_policies(case) -> None:
    from bookplace import make_policy, policy_spec

    name, n_books, options, model, obs = case
    kwargs: dict[str, Any] = dict(options)
    if model is not None:
        kwargs["model"] = model
    try:
        needs_data = policy_spec(name).needs_data
    except ValueError:
        needs_data = False  # an unknown name: make_policy says so below
    if needs_data:
        kwargs["learner"] = _fitted_knn(policy_spec(name))
    policy = make_policy(name, n_books=n_books, **kwargs)
    if policy_spec(name).needs_before_scene or name in ("admm", "bonmin", "miqp_full", "best_of_starts"):
        return  # built only: a before-scene policy's solves are the slow tests' business
    inst = _instance()
    theta = {"good": inst.theta, "nan": np.full(17, np.nan), "short": inst.theta[:5],
             "batch": np.stack([inst.theta, inst.theta]), "junk": "theta"}[obs]  # fmt: skip
    if n_books != 3 or name not in ("constructive", "knn_exact", "mpcc_constructive"):
        return  # predict is fuzzed on the fast Θ-only policies of the instance's N
    action, _ = policy.predict(theta)
    assert np.all(np.isfinite(action))


def _fitted_knn(spec):
    """A tiny fitted learner for data-driven policies: KNN on 6 rows; others get a stand-in with the
    attributes factories read (learners are not fuzzed here)."""
    from types import SimpleNamespace

    if "knn" not in _CACHE:
        from learners.base import ArrayData
        from learners.knn import KNNConfig, KNNProposer
        from solvers.model import BookshelfModel

        rng = np.random.default_rng(0)
        theta = np.tile(_instance().theta, (6, 1)) + rng.normal(0, 1, (6, 17))
        x = np.tile(_solver("mpcc").solve(_instance(), "manual").x, (6, 1))  # a stored solution's layout
        assert x.shape[1] == BookshelfModel(3).layout.n_vars
        data = ArrayData(theta=theta, x=x, binaries=rng.integers(0, 2, (6, 130)))
        _CACHE["knn"] = KNNProposer(KNNConfig(target="x")).fit(data)
    stand_in = SimpleNamespace(member_x_=np.zeros((1, 1)))
    return _CACHE["knn"] if "knn_learner_x" in str(spec.learner) else stand_in


# ---------------------------------------------------------------- (10) learners


@st.composite
def learner_cases(draw):
    rows = draw(st.integers(0, 8))
    width = draw(st.sampled_from([17, 17, 17, 12, 22, 0]))
    row = st.lists(st.floats(-100, 100), min_size=width, max_size=width)
    theta = draw(st.lists(row, min_size=rows, max_size=rows))
    for _ in range(draw(st.sampled_from([0, 0, 0, 1, 3])) if theta and width else 0):  # a few bad entries
        theta[draw(st.integers(0, rows - 1))][draw(st.integers(0, width - 1))] = draw(ANY_FLOAT)
    target = draw(st.sampled_from(["x", "x", "binaries", "y"]))
    k = draw(st.one_of(st.integers(-2, 12), JUNK))
    query = draw(st.sampled_from(["row", "nan", "short", "junk"]))
    artifact = draw(st.sampled_from(["save_load", "junk_meta", "none"]))
    return theta, target, k, query, artifact, draw(st.integers(0, 2**31))


def run_learners(case) -> None:
    from learners.base import ArrayData
    from learners.knn import KNNConfig, KNNProposer

    theta, target, k, query, artifact, rng_seed = case
    rng = np.random.default_rng(rng_seed)
    theta = np.array(theta, dtype=float).reshape(len(theta), -1) if theta else np.zeros((0, 17))
    n = len(theta)
    data = ArrayData(theta=theta, x=rng.normal(size=(n, 87)), binaries=rng.integers(0, 2, (n, 130)))
    knn = KNNProposer(KNNConfig(target=target)).fit(data)
    q = {"row": theta[0] if len(theta) else np.zeros(17), "nan": np.full(17, np.nan), "short": np.zeros(5),
         "junk": "q"}[query]  # fmt: skip
    knn.propose(q, k)
    if artifact == "none":
        return
    with tempfile.TemporaryDirectory() as d:
        knn.save(Path(d) / "a")
        if artifact == "junk_meta":
            meta = json.loads((Path(d) / "a" / "meta.json").read_text())
            key = list(meta)[rng_seed % len(meta)]
            meta[key] = [None, "x", -1, {"a": 1}, 1e308][rng_seed % 5]
            (Path(d) / "a" / "meta.json").write_text(json.dumps(meta))
        KNNProposer.load(Path(d) / "a")


# ---------------------------------------------------------------- the worker


def _targets() -> dict[str, Target]:
    from bookshelf_env import GenerationError
    from learners.base import ArtifactError
    from solvers.result import SolverError

    return {
        "from_theta": Target("from_theta", theta_cases(), run_from_theta, (ValueError,),
                             ("Θ", "Book.", "Shelf.", "stored_poses")),
        "from_dict": Target("from_dict", dict_cases(), run_from_dict, (ValueError,), FIELD_NAMES),
        "verify": Target("verify", placement_cases(), run_verify, (ValueError,), ("placement", "physics")),
        "env": Target("env", env_cases(), run_env, (ValueError, TypeError), ENV_NAMES, KNOWN_ENV),
        "generator": Target("generator", generator_cases(), run_generator,
                            (ValueError, TypeError, GenerationError), GENERATOR_NAMES),
        "physics": Target("physics", physics_cases(), run_physics, (ValueError,),
                          ("book", "sizes", "poses", "Shelf")),
        "solvers": Target("solvers", solver_cases(), run_solvers, (ValueError, SolverError),
                          ("guess", "x ", "binaries", "placement", "shape", "PIQP", "finite", "vector",
                           "MPCC")),
        "policies": Target("policies", policy_cases(), run_policies, (ValueError,),
                           ("policy", "n_books", "option", "profile", "strategy", "obs", "Θ", "MPCC",
                            "time_limit", "k ", "rank_first", "start", "finish", "learner")),
        "learners": Target("learners", learner_cases(), run_learners, (ValueError, ArtifactError),
                           ("theta", "Θ", "k", "target", "x", "binaries", "rows", "artifact", "meta",
                            "array")),
        "evaluate_cli": Target("evaluate_cli", evaluate_cases(), run_evaluate_cli, (CliRefused,), CLI_NAMES),
        "train_cli": Target("train_cli", train_cases(), run_train_cli, (CliRefused,), CLI_NAMES),
    }  # fmt: skip


TARGETS = ("from_theta", "from_dict", "verify", "env", "generator", "physics", "solvers", "policies",
           "learners", "evaluate_cli", "train_cli")  # fmt: skip


def fuzz(name: str, n: int, rng_seed: int) -> dict[str, Any]:
    """Run n hypothesis cases of one target in this process; the counts (see the module docstring)."""
    target = _targets()[name]
    counts: dict[str, Any] = {"target": name, "cases": 0, "accepted": 0}
    counts.update(refused=Counter(), known=Counter(), failures=[])
    start = time.perf_counter()

    @seed(rng_seed)
    @settings(max_examples=n, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(target.strategy)
    def check(case):
        counts["cases"] += 1
        try:
            target.run(case)
        except target.documented as e:
            counts["refused"][type(e).__name__] += 1
            if not any(word in str(e) for word in target.names):
                counts["failures"].append(
                    {"case": repr(case)[:2000], "error": f"unnamed field: {e!r}"[:2000]}
                )
            return
        except Exception as e:  # noqa: BLE001  an undocumented exception: the finding
            error = "".join(traceback.format_exception(e))
            reason = next((why for text, why in target.known if text in error), None)
            if reason is not None:
                counts["known"][reason] += 1
                return
            counts["failures"].append({"case": repr(case)[:2000], "error": error[-3000:]})
            return
        counts["accepted"] += 1

    check()
    counts["refused"], counts["known"] = dict(counts["refused"]), dict(counts["known"])
    counts["seconds"] = round(time.perf_counter() - start, 2)
    return counts


def main(argv: list[str]) -> int:
    if len(argv) != 3 or argv[0] not in TARGETS:
        print(f"usage: python -m tests.fuzz_targets {{{','.join(TARGETS)}}} N SEED", file=sys.stderr)
        return 2
    counts = fuzz(argv[0], int(argv[1]), int(argv[2]))
    print(json.dumps(counts))
    return 1 if counts["failures"] else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
