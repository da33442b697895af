# @package _global_
# Claim C6 (docs/SPEC.md §4): LeCTR beats no teaching, every heuristic baseline and the controls in AUC. Each run
# meta-trains on the domain's training tasks and meta-tests LeCTR, every baseline and the three controls on the same
# held-out tasks and seeds (10 test sessions), learners and (unlimited) budget.
#   python experiments/run.py -m +experiment=c6_lectr_vs_baselines hydra/launcher=joblib
#   (each run's report.md holds its table; python experiments/report.py <sweep> compares across envs)
defaults:
  - override /algo: lectr
  - override /env: hallway

algo:
  compare: [no_teaching, ask_important, ask_uncertain, early_advising, importance_advising, early_correcting,
            correct_important, q_teaching, adhoc_visit, adhoc_td, fixed_advice, teacher_greedy, random_advice]

hydra:
  sweeper:
    params:
      env: hallway,room,repeated_game
