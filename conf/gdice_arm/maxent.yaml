# @package _global_
# G-DICE (α = 0.5) with maximal entropy injection at α_EI = 3% once converged (thesis eq. 4-10, Fig. 4-2).
algo:
  alpha: 0.5
  inject: maxent
  inject_rate: 0.03
