# @package _global_
# Knowledge differs: one agent per session (its role drawn per session) starts knowing half of what 300 optimal steps
# on the session's own task taught it; the other starts fresh (algorithms/teaching/lectr/knowledge.py).
algo:
  knowledge: informed_peer
  informed_level: 0.5
