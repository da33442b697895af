# Cooperative driving on highway-env's multi-lane highway (highway-fast by default), n controlled cars among traffic
# (docs/SPEC.md §2.6). Options and defaults: HighwayConfig in envs/highway/domain.py (env.scenario, env.n_agents, ...).
defaults:
  - /schema/env/highway@_here_
  - _self_
