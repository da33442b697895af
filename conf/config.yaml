# DecTL experiment config: one option from each group, then the run's own settings.
# The main job: python experiments/run.py   (= algo=lectr env=hallway: LeCTR meta-training, then meta-testing)
# Example: python experiments/run.py algo=iql env=hallway env.length=3 seed=1
defaults:
  - algo: lectr
  - env: hallway
  - logger: csv
  - budget: default
  - _self_

seed: 0          # seed of environments, learners and evaluation
device: auto     # auto | cpu | cuda | cuda:N  (auto: CUDA when present)
threads: 0       # torch CPU threads; 0 = torch's default (1 per job in a multirun)
resume: null     # a run directory: continue it from its last checkpoint

hydra:
  run:
    dir: ${dectl_run_dir:${resume},outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  output_subdir: ${dectl_output_subdir:${resume}}
  job:
    chdir: false
