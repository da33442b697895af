# @package _global_
# G-DICE (α = 0.5) with linearly decreasing noise, ω_max = 0.02, r = 1/2000 (Thiery & Scherrer; thesis Fig. 4-2).
algo:
  alpha: 0.5
  noise: linear
  noise_max: 0.02
  noise_rate: 0.0005
