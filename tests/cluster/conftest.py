"""A two-node Ray cluster on loopback, started and stopped by the tests themselves.

``ray start --head`` plus a second ``ray start --address`` on this machine, each with one CPU,
a small object store and no dashboard, in a temporary folder, under a token of their own.
Both run with ``--block`` in a process group of their own, which teardown ends (SIGTERM, then
SIGKILL), whatever the tests did.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

OBJECT_STORE_BYTES = 100 * 1024 * 1024


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _ray_cli() -> str:
    return str(Path(sys.executable).with_name("ray"))


def _start(args: list[str], log: Path, env: dict[str, str]) -> subprocess.Popen:
    with open(log, "w") as f:
        return subprocess.Popen([_ray_cli(), "start", "--block", "--disable-usage-stats", *args], stdout=f, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    for sig, wait_s in ((signal.SIGTERM, 5), (signal.SIGKILL, 5)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait_s)
        except subprocess.TimeoutExpired:
            continue
        # The group may outlive its leader for a moment (raylet, workers): end it too.
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        return


def _wait_port(port: int, proc: subprocess.Popen, log: Path, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"ray start ended early:\n{log.read_text()[-3000:]}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise RuntimeError(f"the Ray head did not open port {port} within {timeout_s:.0f} s:\n{log.read_text()[-3000:]}")


class LoopbackCluster:
    def __init__(self, address: str, root: Path, procs: list[subprocess.Popen]):
        self.address, self.root, self.procs = address, root, procs


@pytest.fixture(scope="session")
def ray_cluster():
    pytest.importorskip("ray")
    # Short: Ray's unix socket paths live under it.
    root = Path(tempfile.mkdtemp(prefix="lcray-"))
    token = secrets.token_hex(16)
    env = {**os.environ, "RAY_AUTH_TOKEN": token}
    env.pop("RAY_ADDRESS", None)
    old = {k: os.environ.get(k) for k in ("RAY_AUTH_TOKEN", "RAY_ADDRESS")}
    os.environ["RAY_AUTH_TOKEN"] = token
    os.environ.pop("RAY_ADDRESS", None)
    port = _free_port()
    common = ["--num-cpus", "1", "--object-store-memory", str(OBJECT_STORE_BYTES), "--node-ip-address", "127.0.0.1"]
    procs: list[subprocess.Popen] = []
    try:
        procs.append(_start(["--head", "--port", str(port), "--include-dashboard", "false", "--temp-dir", str(root), *common],
                            root / "head.log", env))
        _wait_port(port, procs[0], root / "head.log")
        address = f"127.0.0.1:{port}"
        procs.append(_start(["--address", address, *common], root / "node2.log", env))
        _wait_nodes(address, 2, procs, root)
        yield LoopbackCluster(address, root, procs)
    finally:
        for proc in reversed(procs):
            _stop(proc)
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        shutil.rmtree(root, ignore_errors=True)


def _wait_nodes(address: str, n: int, procs: list[subprocess.Popen], root: Path, timeout_s: float = 60.0) -> None:
    import ray

    ray.init(address=address, logging_level="WARNING", log_to_driver=False)
    try:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if sum(1 for node in ray.nodes() if node.get("Alive")) >= n:
                return
            for p in procs:
                if p.poll() is not None:
                    raise RuntimeError(f"a ray node ended early:\n{(root / 'node2.log').read_text()[-3000:]}")
            time.sleep(0.3)
        raise RuntimeError(f"the cluster did not reach {n} nodes within {timeout_s:.0f} s")
    finally:
        ray.shutdown()
