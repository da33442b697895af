"""Ray, for the parts of DecTL that reach beyond one process: the sweep launcher (``hydra/launcher=ray``) and the
simulator workers of ``env=pettingzoo`` (``env.num_workers``). One place starts or joins a Ray cluster, with the
project importable in its workers and a one-sentence error for what cannot work. Ray is the optional ``ray``
extra; it is imported when first needed, never at start-up.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
from pathlib import Path
from typing import Any

log = logging.getLogger("dectl")
PROJECT_ROOT = Path(__file__).resolve().parents[1]
INSTALL_HINT = "pip install -e '.[ray]'"


class ClusterError(RuntimeError):
    """Ray cannot do what was asked; the message says how to fix it."""


def import_ray(what: str):
    try:
        import ray  # the optional extra
    except ImportError:
        raise ClusterError(f"{what} needs Ray, which is not installed: {INSTALL_HINT}") from None
    return ray


def check_reachable(address: str | None, key: str, timeout: float = 3.0) -> None:
    """ClusterError unless a ``host:port`` address accepts a connection (Ray itself retries for a long time)."""
    if not address or address == "auto" or address.startswith(("ray://", "local")):
        return
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout):
            return
    except (OSError, ValueError) as err:
        raise ClusterError(
            f"{key}={address}: no Ray cluster answers there ({err}). Start one with `ray start --head` and pass the "
            "address it prints, use address=auto on a cluster node, or leave the address unset for a local "
            "instance.") from None


def check_resources(request: dict[str, Any], nodes: list[dict[str, float]], key: str) -> None:
    """ClusterError when one task asks for more CPUs or GPUs than any one node has (``nodes``: each alive node's
    resources; Ray would wait forever)."""
    for option, resource in (("num_cpus", "CPU"), ("num_gpus", "GPU")):
        wanted = float(request.get(option) or 0)
        have = max((float(node.get(resource, 0)) for node in nodes), default=0.0)
        if wanted > have:
            raise ClusterError(
                f"{key}.{option}={request.get(option):g} asks each job for more {resource}s than any node of the "
                f"Ray cluster has (at most {have:g}); lower it or add nodes with more {resource}s.")


def node_resources(ray) -> list[dict[str, float]]:
    """The resources of each alive node of the cluster Ray is connected to."""
    return [node["Resources"] for node in ray.nodes() if node.get("Alive")]


def importable_path() -> str:
    """PYTHONPATH for Ray workers: the project and every directory this process added to its import path (a
    factory's module, tests' helpers), before any PYTHONPATH already set; installed packages are left out."""
    installed = {os.path.realpath(p) for p in (sys.prefix, sys.base_prefix, sys.exec_prefix)}
    extra = [p for p in sys.path if p and os.path.isdir(p)
             and not any(os.path.realpath(p).startswith(root) for root in installed)]
    entries = [str(PROJECT_ROOT), *extra, *filter(None, [os.environ.get("PYTHONPATH")])]
    return os.pathsep.join(dict.fromkeys(entries))


def init_ray(what: str, key: str, **init: Any):
    """Ray, started (``address`` None: a local instance) or joined, with this project importable in the workers
    (PYTHONPATH; give ``runtime_env`` to ship the code instead). A running instance is reused."""
    ray = import_ray(what)
    if ray.is_initialized():
        if init.get("address") or init.get("runtime_env"):
            log.info("%s: Ray is already running in this process (e.g. a job of a Ray sweep); using it, not %s",
                     what, {k: v for k, v in init.items() if v is not None})
        return ray
    check_reachable(init.get("address"), f"{key}.address")
    init["address"] = init.get("address") or "local"  # a new instance, even where `ray start` runs a cluster
    if not init.get("runtime_env"):
        init["runtime_env"] = {"env_vars": {"PYTHONPATH": importable_path()}}
    init.setdefault("include_dashboard", False)
    try:
        ray.init(**init)
    except ConnectionError as err:
        raise ClusterError(f"{key}.address={init.get('address')}: {err} Start a cluster with `ray start --head`, "
                           "or leave the address unset for a local instance.") from None
    return ray
