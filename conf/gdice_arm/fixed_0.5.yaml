# @package _global_
# G-DICE with a fixed learning rate α = 0.5 (fast, and prone to early convergence; thesis Fig. 4-2).
algo:
  alpha: 0.5
