"""``--cluster`` and the executor it names: local, ray, or an existing cluster's address."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from labconsole.cluster.executor import Executor

#: ``--cluster`` values besides an address.
MODES = ("local", "ray")


def open_executor(cluster: str = "local", *, workdir: str | Path | None = None, retries: int = 2, **ray_options: Any) -> Executor:
    """The executor for ``--cluster``: ``local``, ``ray`` (the cluster ``RAY_ADDRESS`` names, else
    a Ray instance of this process's own) or an existing cluster's address (``ray://HOST:PORT`` for Ray Client, ``HOST:PORT``
    from a node of the cluster).

    ``workdir`` holds each unit's folder (its checkpoints); for resuming a unit on another node
    it must be storage every node sees. ``retries``: Ray retries of a unit that failed or whose
    worker was lost, before it is reported failed.
    """
    cluster = (cluster or "local").strip()
    if cluster == "local":
        return Executor(workdir)
    from labconsole.cluster.ray_executor import RayExecutor

    return RayExecutor(cluster, workdir=workdir, retries=retries, **ray_options)


def check_cluster(value: str) -> str:
    """argparse type for ``--cluster``: local, ray, ray://HOST:PORT or HOST:PORT."""
    import argparse

    v = value.strip()
    if v in MODES or v.startswith("ray://") or (":" in v and v.rsplit(":", 1)[1].isdigit()):
        return v
    raise argparse.ArgumentTypeError(f"--cluster {value!r}: use local, ray, ray://HOST:PORT (Ray Client) or HOST:PORT (a cluster's GCS address)")


def add_cluster_argument(parser: Any) -> None:
    """The shared ``--cluster`` flag (and ``--cluster-dir``) of the long-run commands."""
    parser.add_argument("--cluster", type=check_cluster, default="local", metavar="local|ray|ray://HOST:PORT",
                        help="where the streams run: local (default, in this process, one after another), ray (the cluster "
                             "$RAY_ADDRESS names, else a Ray instance started for this command), or an existing Ray cluster's address (docs/cluster.md)")
    parser.add_argument("--cluster-dir", metavar="DIR", default=None,
                        help="work folder of the streams' checkpoints (default: a temporary one); on a multi-node cluster, "
                             "storage every node sees, so a lost stream resumes on any node")
