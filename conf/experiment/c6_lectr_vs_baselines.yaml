# @package _global_
# Claim C6 (docs/SPEC.md §4): LeCTR beats no teaching, every heuristic baseline and the controls in AUC. Each run
# meta-trains on the domain's training tasks and meta-tests LeCTR, every baseline and the three controls on the same
# 100 sessions of held-out tasks and seeds, learners and (unlimited) budget, in the default knowledge scenario
# (algo.knowledge=auto: informed_peer on Hallway and the game, fresh learners on Room) with shared sampling;
# 3 meta-training seeds per domain.
#   python experiments/run.py -m +experiment=c6_lectr_vs_baselines
#   python experiments/report.py outputs/multirun/<date>/<time> --methods    (per seed and pooled, Welch tests)
defaults:
  - override /algo: lectr
  - override /env: hallway

threads: 1
algo:
  compare: [no_teaching, ask_important, ask_uncertain, early_advising, importance_advising, early_correcting,
            correct_important, q_teaching, adhoc_visit, adhoc_td, fixed_advice, teacher_greedy, random_advice]

hydra:
  sweeper:
    params:
      env: hallway,room,repeated_game
      seed: 0,1,2
