"""The benchmark harness: suites registered by name, one results schema, one run header.

A suite is a function ``run(args) -> list[Row]`` registered with :func:`suite` under a short
name, with a frozen dataclass of its options (each field a flag, as ``evaluate.py``'s). The
harness, not the suite, records the machine, the load and the code once per run.

Results schema (version 1), JSON lines. A run is one header line followed by its rows; a file
the harness writes holds one run, a file of transcribed figures may hold several::

    {"kind": "run", "schema": 1, "suite": "verify", "params": {...}, "provenance": "measured",
     "started": "2026-12-20T06:40:00Z", "finished": "...", "wall_s": 12.3,
     "command": "python benchmarks/run.py verify --n 300",
     "git": {"commit": "...", "branch": "...", "dirty": false},
     "machine": {"cpu": "AMD EPYC", "cores": 2, "ram_gib": 23.5, "python": "3.11.7",
                 "platform": "...", "packages": {"numpy": "2.4.6", ...}},
     "load": {"start": [1.3, 2.0, 1.9], "end": [...]}}
    {"kind": "row", "suite": "verify", "metric": "median", "value": 0.66, "unit": "ms",
     "params": {"way": "new"}}

A transcribed run (a figure copied from BENCHMARKS.md's history, not measured by the harness) has
``"provenance": "transcribed"``, a ``"source"`` naming the section, and the date, machine, load
and command as that section gives them (``machine.description``, ``load.note``).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

SCHEMA = 1
ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("numpy", "scipy", "pymunk", "casadi", "piqp", "pyscipopt", "gymnasium", "torch")


@dataclass(frozen=True)
class Row:
    """One measured figure: ``metric`` of the suite, qualified by ``params``, in ``unit``."""

    metric: str
    value: float | int | None
    unit: str = ""
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.metric, str) or not self.metric:
            raise ValueError(f"Row.metric must be a non-empty string, got {self.metric!r}")
        value = _plain(self.value)  # numpy scalars as Python numbers
        if isinstance(value, bool):
            value = int(value)
        if value is not None and not isinstance(value, int | float):
            raise ValueError(f"Row.value of {self.metric!r} must be a number or None, got {self.value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            value = None  # JSON has no NaN or inf: no value
        object.__setattr__(self, "value", value)
        object.__setattr__(self, "params", {str(k): _plain(v) for k, v in dict(self.params).items()})


@dataclass(frozen=True)
class Suite:
    """A registered suite: its name, options dataclass, run function and one-line description."""

    name: str
    args: type
    run: Callable[[Any], list[Row]]
    summary: str


SUITES: dict[str, Suite] = {}


def suite(name: str, args: type) -> Callable[[Callable[[Any], list[Row]]], Callable[[Any], list[Row]]]:
    """Register ``run(args) -> list[Row]`` as suite ``name`` with options dataclass ``args``."""
    if not (dataclasses.is_dataclass(args) and args.__dataclass_params__.frozen):  # type: ignore[attr-defined]
        raise TypeError(f"suite {name!r}: its options must be a frozen dataclass, got {args!r}")

    def register(run: Callable[[Any], list[Row]]) -> Callable[[Any], list[Row]]:
        if name in SUITES:
            raise ValueError(f"suite {name!r} is registered twice")
        doc = (sys.modules[run.__module__].__doc__ or run.__doc__ or "").strip()
        SUITES[name] = Suite(name, args, run, doc.splitlines()[0] if doc else "")
        return run

    return register


def _plain(value: Any) -> Any:
    """A JSON-safe copy: paths as strings, tuples as lists, numpy scalars as Python numbers."""
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return value.item()
    return value


def spread(values: Iterable[float], unit: str = "ms", **params: Any) -> list[Row]:
    """Median, p90, p99, mean and max of ``values`` (e.g. times in ms) as rows, and how many."""
    import numpy as np

    v = np.asarray(list(values), dtype=float)
    if v.size == 0:
        return [Row("n", 0, "", params)]
    stats = {
        "median": np.median(v),
        "p90": np.percentile(v, 90),
        "p99": np.percentile(v, 99),
        "mean": v.mean(),
        "max": v.max(),
    }
    return [Row(k, float(x), unit, params) for k, x in stats.items()] + [Row("n", int(v.size), "", params)]


def best_of(fn: Callable[[Any], Any], items: Iterable[Any], repeat: int = 3) -> list[float]:
    """Per-call wall times in ms of ``fn`` over ``items``: the pass (of ``repeat``) with the lowest median."""
    import numpy as np

    items = list(items)
    best: list[float] | None = None
    for _ in range(repeat):
        times = []
        for item in items:
            t0 = time.perf_counter()
            fn(item)
            times.append((time.perf_counter() - t0) * 1e3)
        if best is None or np.median(times) < np.median(best):
            best = times
    return best or []


def share(metric: str, k: int, n: int, **params: Any) -> Row:
    """``k`` of ``n`` as a percentage; the counts ride along in ``params`` as ``k`` and ``of``."""
    return Row(metric, 100.0 * k / n if n else None, "%", {**params, "k": int(k), "of": int(n)})


def params_of(args: Any) -> dict[str, Any]:
    """A suite's options as a JSON-safe dict."""
    return {f.name: _plain(getattr(args, f.name)) for f in dataclasses.fields(args)}


def _now() -> str:
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _git(*argv: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *argv], cwd=ROOT, capture_output=True, text=True, check=False, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_state() -> dict[str, Any]:
    """The commit, branch and whether tracked files differ from it."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "commit": _git("rev-parse", "HEAD"),
        "branch": _git("rev-parse", "--abbrev-ref", "HEAD"),
        "dirty": None if status is None else bool(status),
    }


def _proc_field(path: str, key: str) -> str | None:
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith(key):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def machine() -> dict[str, Any]:
    """The CPU model, cores, RAM, Python and the versions of the packages that set the speed."""
    mem = _proc_field("/proc/meminfo", "MemTotal")
    packages = {}
    for name in PACKAGES:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return {
        "cpu": _proc_field("/proc/cpuinfo", "model name") or platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "cores_usable": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "ram_gib": round(int(mem.split()[0]) / 2**20, 1) if mem else None,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": packages,
    }


def load() -> list[float]:
    """The 1, 5 and 15 minute load averages."""
    return [round(v, 2) for v in os.getloadavg()]


def execute(s: Suite, args: Any, command: str) -> tuple[dict[str, Any], list[Row]]:
    """Run a suite once; the header records machine, load (start and end), code, date and command."""
    started, load_start, t0 = _now(), load(), time.perf_counter()
    rows = s.run(args)
    if not all(isinstance(r, Row) for r in rows):
        raise TypeError(f"suite {s.name!r} must return a list of Row")
    header = {
        "kind": "run",
        "schema": SCHEMA,
        "suite": s.name,
        "params": params_of(args),
        "provenance": "measured",
        "started": started,
        "finished": _now(),
        "wall_s": round(time.perf_counter() - t0, 3),
        "command": command,
        "git": git_state(),
        "machine": machine(),
        "load": {"start": load_start, "end": load()},
    }
    return header, rows


def row_record(suite_name: str, row: Row) -> dict[str, Any]:
    return {
        "kind": "row",
        "suite": suite_name,
        "metric": row.metric,
        "value": row.value,
        "unit": row.unit,
        "params": dict(row.params),
    }


def write_results(path: Path, header: dict[str, Any], rows: Iterable[Row]) -> Path:
    """Write one run atomically (a temporary file in the same folder, then a rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [json.dumps(header, ensure_ascii=False)]
    lines += [json.dumps(row_record(header["suite"], r), ensure_ascii=False) for r in rows]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, path)
    return path


@dataclass(frozen=True)
class Run:
    """A run read back: its header and its row records."""

    header: dict[str, Any]
    rows: list[dict[str, Any]]
    path: Path


def read_results(path: Path) -> list[Run]:
    """The runs of a results file, checked against the schema.

    Raises:
        ValueError: a line is not JSON, a row comes before any header, or a record lacks a field.
    """
    runs: list[Run] = []
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}:{n}: not JSON ({e})") from None
        kind = rec.get("kind")
        if kind == "run":
            missing = {"schema", "suite", "provenance", "started", "command", "machine", "load"} - set(rec)
            if missing or rec["schema"] != SCHEMA:
                raise ValueError(f"{path}:{n}: a run header needs schema {SCHEMA} and {sorted(missing)}")
            runs.append(Run(rec, [], path))
        elif kind == "row":
            missing = {"suite", "metric", "value", "unit", "params"} - set(rec)
            if missing or not runs:
                raise ValueError(f"{path}:{n}: a row needs a run header before it and {sorted(missing)}")
            runs[-1].rows.append(rec)
        else:
            raise ValueError(f"{path}:{n}: kind must be 'run' or 'row', got {kind!r}")
    return runs


def _cell(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.4g}" if abs(value) < 1e5 else f"{value:.0f}"
    return str(value)


def table(rows: list[Row]) -> str:
    """The rows as a Markdown table: params, metric, value, unit."""
    lines = ["| params | metric | value | unit |", "|---|---|---|---|"]
    for r in rows:
        shown = ", ".join(f"{k}={_cell(v)}" for k, v in r.params.items()) or "–"
        lines.append(f"| {shown} | {r.metric} | {_cell(r.value)} | {r.unit} |")
    return "\n".join(lines)


def describe(header: dict[str, Any]) -> str:
    """One line: date, machine, load, commit."""
    m, ld = header["machine"], header["load"]
    where = m.get("description") or f"{m.get('cpu')}, {m.get('cores')} cores, {m.get('ram_gib')} GiB"
    if "start" in ld:
        load_text = f"load {ld['start'][0]:.2f} → {ld['end'][0]:.2f}"
    else:
        load_text = f"load {ld.get('note', '?')}"
    commit = (header.get("git") or {}).get("commit") or "?"
    return f"{header['started']}, {where}, {load_text}, commit {commit[:8]}"
