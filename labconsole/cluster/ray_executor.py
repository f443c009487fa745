"""The executor on Ray: one Ray task per unit, rows back through a small actor as they commit.

- A unit is a Ray task (``max_retries``: a worker lost mid-stream is rerun by Ray; with
  ``retry_exceptions`` a unit that raised is rerun too). Its retry resumes from the unit's work
  folder, so no committed row is lost or repeated.
- Rows go to :class:`RowSink`, an actor that keeps each ``(key, index)`` once and hands new
  ones to the driver, which polls it while it waits: rows come back as they finish, and one
  progress bar counts them across the cluster.
- Work folders: the driver drops a marker file in its work folder; a worker that sees it uses
  the shared folder (same machine, or storage every node mounts). One that does not works in a
  folder of its own node and ships the unit's files back with its result, so the gathered
  results are complete either way; only resuming on another node needs the shared folder.
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any, Callable, Sequence

import ray

from labconsole.cluster.executor import ClusterError, Executor, RowEvent, UnitResult, _check_keys, _progress
from labconsole.cluster.units import Unit

#: Files a worker does not ship back: the working bank is restored from its last copy anyway.
_NOT_SHIPPED = ("bank.duckdb", "bank.duckdb.wal")
#: Seconds between polls of the row actor while units run.
POLL_S = 0.2
#: Ray 2.61 has no bind-address option: every server of an instance (GCS, raylet, object manager,
#: workers, agents, the driver's core worker) binds the node's IP, the machine's primary address
#: by default. With this variable false Ray takes the loopback address as the node's IP, as it
#: does for its local-only instances on macOS and Windows, so an instance of our own listens on
#: 127.0.0.1 only (tests/cluster/test_ray_loopback.py). Ray reads it when it is imported.
LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


@ray.remote(num_cpus=0)
class RowSink:
    """Each unit's committed rows, each ``(key, index)`` kept once, and who sent them."""

    def __init__(self) -> None:
        self.rows: dict[str, dict[int, Any]] = {}
        self.attempts: dict[str, int] = {}
        self.where: dict[str, tuple[int, str]] = {}
        self.new: list[tuple[str, int, Any, int, int, str]] = []

    def started(self, key: str, pid: int, node: str) -> int:
        self.attempts[key] = self.attempts.get(key, 0) + 1
        self.where[key] = (pid, node)
        return self.attempts[key]

    def put(self, key: str, index: int, row: Any) -> bool:
        seen = self.rows.setdefault(key, {})
        if index in seen:
            return False
        seen[index] = row
        pid, node = self.where.get(key, (0, ""))
        self.new.append((key, index, row, self.attempts.get(key, 1), pid, node))
        return True

    def drain(self) -> list[tuple[str, int, Any, int, int, str]]:
        out, self.new = self.new, []
        return out

    def sync(self) -> bool:
        """Answered after every earlier call of the same caller (Ray runs them in order)."""
        return True

    def reset(self) -> None:
        self.__init__()

    def attempts_of(self) -> dict[str, int]:
        return dict(self.attempts)


def _run_unit(unit: Unit, workdir: str, sink: Any, marker: str) -> dict[str, Any]:
    """The body of a unit's Ray task (module level, so workers import it rather than unpickle it)."""
    t0, c0 = time.perf_counter(), time.process_time()
    # Calls to the sink are not waited for: Ray delivers one caller's calls in order, and a row
    # lost with a dying worker is sent again by the retry (a resumed unit yields its committed
    # rows first). One call is waited for at the end, so the rows are in before the result.
    sink.started.remote(unit.key, os.getpid(), ray.get_runtime_context().get_node_id())
    wd = Path(workdir)
    shared = (wd.parent / marker).exists()
    if not shared:
        wd = Path(tempfile.gettempdir()) / "labconsole-cluster" / marker.lstrip(".") / unit.key
    for index, row in unit.run(wd):
        sink.put.remote(unit.key, index, row)
    ray.get(sink.sync.remote())
    files = None
    if not shared:
        files = {p.name: p.read_bytes() for p in wd.iterdir() if p.is_file() and p.name not in _NOT_SHIPPED}
    return {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "files": files}


def connect(cluster: str, *, num_cpus: int | None = None, object_store_mb: int | None = None) -> dict[str, Any]:
    """Connect this process to Ray for ``cluster`` (``ray`` or an address); returns what it did.

    ``ray``: the cluster ``RAY_ADDRESS`` names if it is set, else a new instance of this
    process's own (no dashboard, a small object store; it ends with the command). An address:
    join that cluster; its nodes must have this package installed (docs/cluster.md).
    """
    if ray.is_initialized():
        return {"address": "already connected", "started_here": False, "startup_s": 0.0, "owned": False}
    env_vars = {k: os.environ[k] for k in ("MUJOCO_GL", "PYTHONHASHSEED") if k in os.environ}
    common: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": False, "runtime_env": {"env_vars": env_vars} if env_vars else None}
    t0 = time.perf_counter()
    started = False
    restore: Callable[[], None] | None = None
    try:
        if cluster == "ray" and os.environ.get("RAY_ADDRESS"):
            ray.init(address=os.environ["RAY_ADDRESS"], **common)
        elif cluster == "ray":
            # A private instance ("local"), not whatever Ray runs on this machine: on a shared
            # machine that may be someone else's run, which ends when theirs does. On loopback
            # only: nothing of it is reachable from the network.
            mb = object_store_mb or int(os.environ.get("LABCONSOLE_RAY_OBJECT_STORE_MB", "256"))
            restore = _loopback_only()
            try:
                ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, object_store_memory=mb * 1024 * 1024, **common)
            except BaseException:
                restore()
                raise
            started = True
        else:
            ray.init(address=cluster, **common)
    except Exception as exc:  # Ray's own errors: say what was tried and what to check
        raise ClusterError(f"could not connect to Ray at {cluster!r}: {type(exc).__name__}: {exc}. Check that the cluster is up "
                           f"(ray status), that its Ray version is {ray.__version__}, and that its auth token is set "
                           f"(RAY_AUTH_TOKEN or ~/.ray/auth_token; docs/cluster.md)") from exc
    return {"address": cluster, "started_here": started, "startup_s": round(time.perf_counter() - t0, 3), "owned": True,
            "restore": restore}


def _loopback_only() -> Callable[[], None]:
    """Make the instance about to start take 127.0.0.1 as its node IP (see ``LOOPBACK_ENV``): in the
    environment its processes inherit, and in this process, which read it when it imported Ray.
    Returns what puts both back (after the instance is shut down)."""
    from ray._private import ray_constants

    before_env, before_const = os.environ.get(LOOPBACK_ENV), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[LOOPBACK_ENV] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False

    def restore() -> None:
        ray_constants.ENABLE_RAY_CLUSTER = before_const
        if before_env is None:
            os.environ.pop(LOOPBACK_ENV, None)
        else:
            os.environ[LOOPBACK_ENV] = before_env

    return restore


class RayExecutor(Executor):
    """Units as Ray tasks on a local or existing cluster."""

    name = "ray"

    def __init__(self, cluster: str = "ray", *, workdir: str | Path | None = None, retries: int = 2,
                 cpus_per_unit: float = 1.0, num_cpus: int | None = None, object_store_mb: int | None = None) -> None:
        super().__init__(workdir)
        self.cluster, self.retries, self.cpus_per_unit = cluster, retries, cpus_per_unit
        self.connection = connect(cluster, num_cpus=num_cpus, object_store_mb=object_store_mb)
        self._sink: Any = None

    def describe(self) -> dict[str, Any]:
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        return {"executor": self.name, "cluster": self.cluster, "nodes": len(nodes),
                "cpus": ray.cluster_resources().get("CPU", 0), "started_here": self.connection["started_here"],
                "startup_s": self.connection["startup_s"], "ray": ray.__version__}

    def run(self, units: Sequence[Unit], *, on_row: Callable[[RowEvent], None] | None = None,
            progress: bool | Any = False) -> list[UnitResult]:
        _check_keys(units)
        bar = _progress(progress, units)
        marker = f".driver-{uuid.uuid4().hex[:12]}"
        (self.workdir / marker).touch()
        if self._sink is None:  # one per executor: an actor costs a worker process to start
            self._sink = RowSink.remote()
        else:
            ray.get(self._sink.reset.remote())
        sink = self._sink
        task = ray.remote(_run_unit).options(max_retries=self.retries, retry_exceptions=True, num_cpus=self.cpus_per_unit)
        refs = {task.remote(unit, str(self.unit_dir(unit)), sink, marker): unit for unit in units}
        rows: dict[str, dict[int, Any]] = {u.key: {} for u in units}
        ended: dict[str, UnitResult] = {}

        def drain() -> None:
            for key, index, row, attempt, pid, node in ray.get(sink.drain.remote()):
                rows[key][index] = row
                event = RowEvent(key, index, row, attempt, pid, node)
                if bar is not None:
                    bar.row(event)
                if on_row is not None:
                    on_row(event)

        pending = list(refs)
        try:
            while pending:
                # Everything that finished within the poll interval, then one drain of the rows.
                done, pending = ray.wait(pending, num_returns=len(pending), timeout=POLL_S)
                drain()
                for ref in done:
                    unit = refs[ref]
                    try:
                        out = ray.get(ref)
                        if out["files"]:
                            self._unpack(unit, out["files"])
                        ended[unit.key] = UnitResult(unit.key, "ok", wall_s=out["wall_s"], workdir=str(self.unit_dir(unit)), cpu_s=out["cpu_s"])
                    except Exception as exc:  # the unit failed through all its retries
                        ended[unit.key] = UnitResult(unit.key, "failed", error=_error_text(exc), workdir=str(self.unit_dir(unit)))
                    if bar is not None:
                        bar.unit_done(ended[unit.key])
            drain()
            attempts = ray.get(sink.attempts_of.remote())
        finally:
            (self.workdir / marker).unlink(missing_ok=True)
            if bar is not None:
                bar.close()
        results = []
        for unit in units:
            r = ended[unit.key]
            r.rows = [rows[unit.key][i] for i in sorted(rows[unit.key])]
            r.attempts = attempts.get(unit.key, 1)
            results.append(r)
        return results

    def _unpack(self, unit: Unit, files: dict[str, bytes]) -> None:
        wd = self.unit_dir(unit)
        wd.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            (wd / name).write_bytes(data)

    def close(self) -> None:
        if self._sink is not None and ray.is_initialized():
            ray.kill(self._sink)
            self._sink = None
        if self.connection.get("owned") and ray.is_initialized():
            ray.shutdown()
        if self.connection.get("restore") is not None:
            self.connection.pop("restore")()
        super().close()


def _error_text(exc: BaseException) -> str:
    """The unit's own error when Ray wraps it (RayTaskError), else Ray's (e.g. a lost worker)."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        return f"{type(cause).__name__}: {cause}"
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"
