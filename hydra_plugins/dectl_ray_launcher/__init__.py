"""``hydra/launcher=ray``: every job of a sweep as a Ray task, on a local Ray instance or an existing cluster.

A thin Hydra launcher on Ray's own API (jobs as ``ray.remote`` tasks with per-job ``num_cpus``/``num_gpus``), in
the project because the upstream ``hydra-ray-launcher`` pins ``cloudpickle<3`` and pulls boto3. Ray is imported
only when a sweep launches, so plugin discovery stays fast and the base install does not need the ``ray`` extra.
"""
