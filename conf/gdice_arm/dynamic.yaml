# @package _global_
# G-DICE with the dynamic schedule α_k = α₀ − α₀(1 − 1/k)^β, α₀ = 0.5, β = 15 (Kroese et al.; thesis Fig. 4-2).
algo:
  alpha: 0.5
  schedule: dynamic
  schedule_beta: 15.0
