# @package _global_
# Heterogeneous teammates: a tabular Q-learner and a tabular actor-critic.
algo:
  team: [q, actor_critic]
