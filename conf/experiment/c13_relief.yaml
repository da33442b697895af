# @package _global_
# Claim C13 (docs/SPEC.md §4; thesis Fig. 3-11): on the health-aware disaster relief mission (§2.11, DecTL's
# definition), policies planned with the HBNI-learned macro-observation model do as well as with the true model and
# far better than with the noise-agnostic SSBF model, once all are flown with the HBNI-filtered perception; health
# awareness lowers the vehicles lost. Arms conf/c13_arm/*.yaml (G-DICE and Dec-HDRQN × true, HBNI, SSBF models and
# the health-unaware control; G-DICE on the physical layer), each job seed-batched over 10 seeds; relief_deploy.py
# adds the controls (uniformly random macro-actions, a scripted health-aware heuristic) on the same deployed episodes.
#   python experiments/run.py -m +experiment=c13_relief
#   python experiments/relief_deploy.py outputs/multirun/<date>/<time>   # every policy flown as deployed
#   python experiments/report.py outputs/multirun/<date>/<time> --value value --file deployed.json --versus gdice_hbni
defaults:
  - /c13_arm: gdice_hbni
  - override /env: relief

seeds: 10

hydra:
  sweeper:
    params:
      c13_arm: gdice_true,gdice_hbni,gdice_ssbf,gdice_unaware,dec_hdrqn_true,dec_hdrqn_hbni,dec_hdrqn_ssbf,dec_hdrqn_unaware,gdice_physics
