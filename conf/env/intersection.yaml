# Cooperative driving through highway-env's four-way intersection, n controlled cars among traffic (docs/SPEC.md §2.6).
# Options and defaults: IntersectionConfig in envs/highway/domain.py (env.n_agents, env.num_workers, env.duration, ...).
defaults:
  - /schema/env/intersection@_here_
  - _self_
