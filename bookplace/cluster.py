"""Ray for the sweeps (``train.py generate`` and ``evaluate.py`` with ``--backend ray``): joining a
running cluster or starting a private one, in one place; and :class:`LocalCluster`, a cluster of
several Ray nodes on this machine (``ray start --head``, then ``ray start --address`` per further
node), which the slow tests and the ``ray_sweep`` benchmark start, kill a node of, and stop.

Ray is the ``cluster`` extra and imported lazily: without it the error names the extra.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class ClusterError(ValueError):
    """The Ray cluster cannot be joined, or lost work for good: one line to the user, exit 2."""


RAY_MISSING = "the ray backend needs Ray: pip install 'bookplace[cluster]' (or pip install ray)"


def import_ray() -> Any:
    """The ``ray`` module.

    Raises:
        ImportError: Ray is not installed (the message names the ``cluster`` extra).
    """
    try:
        import ray
    except ImportError as e:
        raise ImportError(RAY_MISSING) from e
    return ray


def join_ray(address: str | None, num_cpus: int, runtime_env: dict[str, Any] | None = None) -> bool:
    """Join the cluster at ``address`` (``auto``, ``host:port``; None: ``$RAY_ADDRESS``, else start a
    private Ray of ``num_cpus`` CPUs); whether this call started Ray (and must shut it down).
    Ray's own logging is at ERROR, its workers' output is not forwarded.

    Raises:
        ImportError: no Ray (the ``cluster`` extra).
        ClusterError: nobody answers at ``address`` (one line naming it).
    """
    ray = import_ray()
    if ray.is_initialized():
        return False
    address = address or os.environ.get("RAY_ADDRESS")
    quiet = {"log_to_driver": False, "logging_level": logging.ERROR, "runtime_env": runtime_env}
    if address:  # a running cluster: num_cpus may not be given when joining one
        check_reachable(address)  # Ray itself retries a dead address for minutes, printing as it goes
        try:
            ray.init(address=address, **quiet)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise ClusterError(f"cannot join the Ray cluster at {address!r}: {e}") from None
    else:  # "local": a private instance, even when `ray start` runs on this machine
        # (ray.init() would join that cluster and then refuse num_cpus)
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, **quiet)
    return True


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast when nobody listens at the cluster address (``host:port``, ``ray://host:port``, or
    ``auto``: the address the last ``ray start`` on this machine left).

    Raises:
        ClusterError: the address cannot be parsed, or its port does not accept a connection.
    """
    target: str | None = address.removeprefix("ray://")
    if address == "auto":
        try:  # Ray's own reading of "auto" (RAY_ADDRESS, then the address file of `ray start`)
            from ray._private.services import canonicalize_bootstrap_address

            target = canonicalize_bootstrap_address("auto")
        except Exception:  # noqa: BLE001 (a private helper: without it, ray.init judges "auto")
            return
        if target is None:
            return  # no running cluster on record: ray.init says so at once
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise ClusterError(f"--ray-address {address!r} is not host:port, ray://host:port or auto")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        shown = address if target == address else f"{address} ({target})"
        raise ClusterError(
            f"cannot join the Ray cluster at {shown}: nothing answers there ({e.strerror or e}); start it "
            "with `ray start --head` or check the address"
        ) from None


def _tree(pgid: int) -> list[int]:
    """The processes of group ``pgid`` and all their descendants (Linux: read from /proc)."""
    parent, group = {}, {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # ended meanwhile
        pid = int(stat.parent.name)
        parent[pid], group[pid] = int(fields[1]), int(fields[2])
    found = {pid for pid, g in group.items() if g == pgid}
    grew = True
    while grew:
        more = {pid for pid, ppid in parent.items() if ppid in found} - found
        found |= more
        grew = bool(more)
    return sorted(found)


def free_port() -> int:
    """A TCP port nobody listens on now (the OS's choice)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class NodeProcess:
    """One ``ray start --block`` of a :class:`LocalCluster`: its process, the leader of a session
    of its own that holds every process of the node (raylet, workers, ...)."""

    process: subprocess.Popen
    num_cpus: int
    head: bool


class LocalCluster:
    """A Ray cluster of several nodes on this machine, each its own ``ray start --block`` in its own
    process group, so one node can be killed (``kill_node``: SIGKILL to its whole group, a lost
    node) and the rest stopped without touching any other Ray on the machine.

    The commands are the documented ones: ``ray start --head --port P --num-cpus C`` and
    ``ray start --address 127.0.0.1:P --num-cpus C`` for every further node. Linux (process groups).

        with LocalCluster(cpus=(1, 1)) as cluster:
            evaluate(EvalConfig(..., backend="ray", ray_address=cluster.address))
    """

    def __init__(self, cpus: tuple[int, ...] = (1, 1), start_timeout_s: float = 90.0) -> None:
        if not cpus or any(c < 1 for c in cpus):
            raise ValueError(f"LocalCluster.cpus must be one or more CPU counts >= 1, got {cpus!r}")
        self.cpus = tuple(cpus)
        self.start_timeout_s = start_timeout_s
        self.port = free_port()
        self.address = f"127.0.0.1:{self.port}"
        self.nodes: list[NodeProcess] = []
        self._logs = Path(tempfile.mkdtemp(prefix="bookplace-ray-"))

    def command(self, index: int) -> list[str]:
        """The ``ray start`` command line of node ``index`` (0: the head)."""
        base = [sys.executable, "-m", "ray.scripts.scripts", "start", "--block", "--disable-usage-stats"]
        base += ["--num-cpus", str(self.cpus[index])]
        if index == 0:
            return [*base, "--head", "--port", str(self.port), "--include-dashboard", "false"]
        return [*base, "--address", self.address]

    def start(self) -> LocalCluster:
        """Start the head, then the other nodes one by one, each waited for until the cluster has it."""
        import_ray()  # no Ray: the message naming the extra, before any process is started
        for index in range(len(self.cpus)):
            log = open(self._logs / f"node{index}.log", "wb")  # noqa: SIM115 (the process keeps it)
            proc = subprocess.Popen(
                self.command(index), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
            self.nodes.append(NodeProcess(proc, self.cpus[index], index == 0))
            self._wait_for(index + 1)
        return self

    def _wait_for(self, alive: int) -> None:
        deadline = time.monotonic() + self.start_timeout_s
        while time.monotonic() < deadline:
            for i, node in enumerate(self.nodes):
                if node.process.poll() is not None:
                    raise RuntimeError(f"ray start of node {i} exited: see {self._logs / f'node{i}.log'}")
            if self.alive_nodes() >= alive:
                return
            time.sleep(0.5)
        raise RuntimeError(f"the local Ray cluster did not reach {alive} nodes in {self.start_timeout_s} s")

    def alive_nodes(self) -> int:
        """How many nodes the cluster counts alive, asked by a short-lived driver of its own (0 while
        the head does not answer), so this process stays out of Ray."""
        probe = (
            "import logging, sys, ray\n"
            "ray.init(address=sys.argv[1], logging_level=logging.ERROR, log_to_driver=False)\n"
            "print(sum(1 for n in ray.nodes() if n['Alive']))\n"
        )
        try:
            out = subprocess.run(
                [sys.executable, "-c", probe, self.address], capture_output=True, text=True, timeout=60
            )
        except subprocess.TimeoutExpired:
            return 0
        lines = out.stdout.split()
        return int(lines[-1]) if out.returncode == 0 and lines and lines[-1].isdigit() else 0

    def kill_node(self, index: int) -> None:
        """SIGKILL every process of node ``index`` at once (its group, and its Ray workers, which
        start sessions of their own): the node is lost, as a machine that dies."""
        node = self.nodes[index]
        for pid in _tree(node.process.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        node.process.wait(timeout=30)

    def stop(self) -> None:
        """Stop every node still running, the others before the head: SIGTERM to its ``ray start``
        (Ray's own orderly shutdown of the node), then SIGKILL to whatever of its group is left."""
        for node in reversed(self.nodes):
            if node.process.poll() is None:
                node.process.terminate()
                try:
                    node.process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    pass
            self._reap_group(node.process.pid)
            self._forget_address()
            try:
                node.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                pass

    def _forget_address(self) -> None:
        """Remove the address file ``ray start`` left (what ``ray.init("auto")`` reads) if it names
        this cluster: after it is gone, "auto" must not find it."""
        current = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
        try:
            if current.read_text().strip().endswith(f":{self.port}"):
                current.unlink()
        except OSError:
            pass

    @staticmethod
    def _reap_group(pgid: int) -> None:
        """SIGKILL what is left of a node's process group (a worker its raylet did not take along)."""
        try:
            os.killpg(pgid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass

    def __enter__(self) -> LocalCluster:
        try:
            return self.start()
        except BaseException:
            self.stop()
            raise

    def __exit__(self, *exc: object) -> None:
        self.stop()
