# @package _global_
# Knowledge differs by cell: the cells are dealt out among the agents per session and each starts knowing its part,
# so each must teach at some cells and learn at others (Hallway; algorithms/teaching/lectr/knowledge.py).
algo:
  knowledge: split_knowledge
  informed_level: 1.0
