"""The sweep's chunks as Ray tasks (``evaluate.py --backend ray``): the same jobs and records as the
process backend, on a private Ray or on a cluster.

The driver fits (or loads) every learner once and puts it into Ray's object store as the files of
its artifact (``meta.json`` and ``arrays.npz``, :func:`learners.base.save_artifact`: no pickle in
them; a learner without ``save``, a plugin's, travels as the object, by Ray's own serialization).
A Ray worker builds each policy once, from the artifact it fetches the first time it needs it
(checked like ``--learner-path``), and keeps it for the later tasks of the same run identity.
Tasks hand their records back; only the driver writes them. A task whose worker or node is lost is
run again by Ray (:data:`TASK_RETRIES`); one lost for good ends the sweep with a
:class:`~bookplace.cluster.ClusterError`, and a rerun resumes from what the driver wrote.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import bookplace
from bookplace.cluster import ClusterError, import_ray
from bookplace.evaluation.chunks import Job, build_policy, cached_policy, solve_items
from bookplace.policies.registry import add_spec, available_policies, learner_artifact

TASK_RETRIES = 3  # Ray reruns a task this often when its worker process or node dies


def worker_env() -> dict[str, Any]:
    """The Ray job's runtime env: this checkout's packages first on the workers' ``PYTHONPATH`` (a
    node started elsewhere may have none of it, or another copy), the node's own path after it."""
    root = str(Path(bookplace.__file__).resolve().parents[1])
    return {"env_vars": {"PYTHONPATH": root + os.pathsep + "${PYTHONPATH}"}}


def pack_learner(learner: Any) -> dict[str, Any]:
    """What the object store carries of a fitted learner: its artifact's files by name, or (a
    learner that cannot be saved) the object itself."""
    if learner is None:
        return {"kind": "none"}
    if not hasattr(learner, "save"):
        return {"kind": "object", "learner": learner}
    with tempfile.TemporaryDirectory(prefix="bookplace-learner-") as tmp:
        folder = Path(tmp) / "artifact"
        learner.save(folder)
        files = {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}
    return {"kind": "artifact", "files": files}


def unpack_learner(method: str, n_books: int, packed: dict[str, Any]) -> Any:
    """The learner :func:`pack_learner` packed, loaded back (an artifact through ``learner_artifact``,
    the checked loader of ``--learner-path``)."""
    if packed["kind"] == "none":
        return None
    if packed["kind"] == "object":
        return packed["learner"]
    with tempfile.TemporaryDirectory(prefix="bookplace-learner-") as tmp:
        for name, blob in packed["files"].items():
            (Path(tmp) / name).write_bytes(blob)
        return learner_artifact(method, tmp, n_books)


def ray_chunk(job: Job, learner: list[Any]) -> tuple[list[dict], dict[str, Any]]:
    """A Ray task: the records of one chunk, and where and how long it ran. ``learner`` is a list
    holding the packed learner's object ref (or nothing), so Ray does not fetch it for every task:
    the worker does, once per policy it builds."""
    ray = import_ray()
    start = time.perf_counter()
    args, spec, size, _, identity = job
    if spec.name not in available_policies():
        add_spec(spec)  # a worker learns an entry registered by import path in the driver

    def make() -> Any:
        packed = ray.get(learner[0]) if learner else {"kind": "none"}
        return build_policy(args, spec.name, unpack_learner(spec.name, args.n_books, packed))

    policy, built = cached_policy((spec.name, size, identity), make)
    build_s = time.perf_counter() - start
    records = solve_items(job, policy)
    where = {
        "node": ray.get_runtime_context().get_node_id(),
        "pid": os.getpid(),
        "bookplace": str(Path(bookplace.__file__).resolve().parents[1]),
    }
    return records, {
        **where,
        "built": built,
        "build_s": build_s,
        "task_s": time.perf_counter() - start,
        "solve_s": sum(r["solve_time_s"] for r in records),
    }


def ray_chunks(
    jobs: list[Job], learners: dict[tuple[str, int], Any], stats: dict[str, Any] | None = None
) -> Iterator[list[dict]]:
    """Every job as a Ray task (Ray joined already), the records as they come. Each learner goes
    into the object store once. ``stats``, when given, gets each task's timings under ``"tasks"``
    and the wall clock from the first submission under ``"wall_s"``.

    Raises:
        ClusterError: a task was lost for good (its retries spent, or the cluster went away).
    """
    ray = import_ray()
    from ray.exceptions import RayError, RayTaskError

    start = time.perf_counter()
    refs = {key: ray.put(pack_learner(learner)) for key, learner in learners.items()}
    task = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(ray_chunk)
    pending = []
    for job in jobs:
        ref = refs.get((job[1].name, job[2]))
        pending.append(task.remote(job, [] if ref is None else [ref]))
    tasks = [] if stats is None else stats.setdefault("tasks", [])
    written = 0
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        try:
            records, timing = ray.get(ready[0])
        except RayTaskError as e:  # the task's own exception: raised as itself, as the process backend does
            raise e.as_instanceof_cause() from None
        except RayError as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ClusterError(
                f"a Ray task was lost ({type(e).__name__}: {first}); the {written} records received "
                "before it are written: run the same command again to resume"
            ) from None
        written += len(records)
        tasks.append(timing)
        if stats is not None:
            stats["wall_s"] = time.perf_counter() - start
        yield records
