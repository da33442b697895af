"""Ray, for the parts of DecTL that reach beyond one process: the sweep launcher (``hydra/launcher=ray``) and the
simulator workers of ``env=pettingzoo`` (``env.workers``). One place starts or joins a Ray cluster, with the
project importable in its workers and a one-sentence error for what cannot work. Ray is the optional ``ray``
extra; it is imported when first needed, never at start-up.
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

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


def check_resources(request: dict[str, Any], available: dict[str, float], key: str) -> None:
    """ClusterError when one task asks for more CPUs or GPUs than the whole cluster has (Ray would wait forever)."""
    for option, resource in (("num_cpus", "CPU"), ("num_gpus", "GPU")):
        wanted, have = float(request.get(option) or 0), float(available.get(resource, 0))
        if wanted > have:
            raise ClusterError(
                f"{key}.{option}={request.get(option):g} asks each job for more {resource}s than the Ray cluster has "
                f"({have:g}); lower it or add nodes with {resource}s.")


def init_ray(what: str, key: str, **init: Any):
    """Ray, started (``address`` None: a local instance) or joined, with this project importable in the workers
    (PYTHONPATH; give ``runtime_env`` to ship the code instead). A running instance is reused."""
    ray = import_ray(what)
    if ray.is_initialized():
        return ray
    check_reachable(init.get("address"), f"{key}.address")
    if not init.get("runtime_env"):
        path = os.pathsep.join(filter(None, [str(PROJECT_ROOT), os.environ.get("PYTHONPATH")]))
        init["runtime_env"] = {"env_vars": {"PYTHONPATH": path}}
    init.setdefault("include_dashboard", False)
    try:
        ray.init(**init)
    except ConnectionError as err:
        raise ClusterError(f"{key}.address={init.get('address')}: {err} Start a cluster with `ray start --head`, "
                           "or leave the address unset for a local instance.") from None
    return ray
