"""Issue 25: a Ray instance that ``--cluster ray`` starts for one command listens on loopback
only: its GCS, raylet, object manager, agents, workers and the driver. Checked on the sockets
themselves (psutil reads /proc/net/tcp{,6}), for every process the executor started."""

from __future__ import annotations

import ipaddress
import os
import sys
from pathlib import Path

import psutil
import pytest

pytestmark = pytest.mark.slow  # a Ray instance starts (~10-30 s on a loaded machine)


def _rows(workdir: Path, n: int):
    for i in range(n):
        yield i, {"pid": os.getpid(), "i": i}


def _loopback(ip: str) -> bool:
    addr = ipaddress.ip_address(ip.split("%")[0])
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        addr = addr.ipv4_mapped
    return addr.is_loopback


def _listening(pids: set[int]) -> list[tuple[int, str, str, int]]:
    out = []
    for c in psutil.net_connections(kind="inet"):
        if c.status == psutil.CONN_LISTEN and c.pid in pids:
            out.append((c.pid, psutil.Process(c.pid).name(), c.laddr.ip, c.laddr.port))
    return out


def test_a_ray_instance_of_our_own_listens_on_loopback_only(tmp_path, monkeypatch):
    from labconsole.cluster import FnStreamUnit, open_executor

    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import a test module
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    me = psutil.Process()
    with open_executor("ray", workdir=tmp_path, num_cpus=1) as ex:
        results = ex.run([FnStreamUnit("u", _rows, 2, (2,))])  # a worker started and ran
        assert results[0].ok and len(results[0].rows) == 2
        pids = {me.pid, *(p.pid for p in me.children(recursive=True))}
        sockets = _listening(pids)
    worker = results[0].rows[0]["pid"]
    assert worker in pids, "the unit ran in a worker of this instance"
    names = {name for _, name, _, _ in sockets}
    assert {"gcs_server", "raylet"} <= names, sockets  # the check saw the instance's servers
    exposed = [s for s in sockets if not _loopback(s[2])]
    assert not exposed, f"listening beyond loopback: {exposed}"


def test_the_loopback_setting_is_put_back_after_the_instance(tmp_path, monkeypatch):
    from ray._private import ray_constants

    from labconsole.cluster import open_executor
    from labconsole.cluster.ray_executor import LOOPBACK_ENV

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv(LOOPBACK_ENV, raising=False)
    before = ray_constants.ENABLE_RAY_CLUSTER
    with open_executor("ray", workdir=tmp_path, num_cpus=1):
        assert os.environ[LOOPBACK_ENV] == "0" and ray_constants.ENABLE_RAY_CLUSTER is False
    assert LOOPBACK_ENV not in os.environ and ray_constants.ENABLE_RAY_CLUSTER == before
