# @package _global_
# Teaching for transfer: agent 1 is pre-trained on a longer hallway (8 cells), agent 0 is new.
algo:
  pretrain_agent: 1
  pretrain_env: {length: 8}
  pretrain_frames: 6000
  randomize: false  # the pre-trained learner knows one task: the sessions keep it
