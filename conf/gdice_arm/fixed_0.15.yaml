# @package _global_
# G-DICE with a fixed learning rate α = 0.15 (slow and steady; thesis Fig. 4-2).
algo:
  alpha: 0.15
