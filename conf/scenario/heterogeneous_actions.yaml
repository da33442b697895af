# @package _global_
# Heterogeneous action spaces: agent 1 can also jump two cells; advice uses only the actions both have.
env:
  jumpers: [1]
