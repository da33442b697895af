# LeCTR: learning when and what to advise (SPEC.md §3.5); see algorithms/lectr.py. The main job:
#   python experiments/run.py algo=lectr env=hallway
# Lengths are LeCTR's own (the budget group is not used except budget.progress).
name: lectr
learner:
  kind: q
  lr: 0.1
  beta: 0.2
  epsilon_start: 1.0
  epsilon_end: 0.05
  epsilon_frames: 2000   # per session: sessions are shorter than a standard run
  actor_lr: 0.1
  td_ema: 0.1
team: []
meta_reward: veg         # veg | jvg | qtr | tdg
veg_threshold: 0.0
jvg_episodes: 1
cost: 0.0                # communication cost per advice, subtracted from the meta-reward
budget: null             # advice per agent and session (null = unlimited)
priority: null
sessions: 32             # meta-training sessions run at once
rounds: 8                # meta-training rounds (learners re-initialised each round)
session_frames: 3000
update_every: 4         # steps between advising-policy updates
test_sessions: 10
test_frames: 3000
eval_every: 250
eval_episodes: 10
hidden: 64
actor_lr: 0.0003
critic_lr: 0.001
meta_gamma: 0.9
entropy: 0.01
target_tau: 0.01
advisors: null           # a LeCTR run directory: start from its advisers.pt
compare: [no_teaching]   # baselines meta-tested on the same seeds (c6 preset: all of them)
pretrain_agent: null     # transfer: this agent's learner starts every session pre-trained ...
pretrain_env: {}         # ... on the related task with these env options (e.g. {length: 8})
pretrain_frames: 3000
