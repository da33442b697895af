# DecTL experiment config: one option from each group, then the run's own settings.
# The main job: python experiments/run.py   (= algo=lectr env=hallway: LeCTR meta-training, then meta-testing)
# Example: python experiments/run.py algo=iql env=hallway env.length=3 seed=1
# The run's own settings (TopConfig in runtime/config.py): seed=0, seeds=1 (seed-batched: train seeds seed..seed+seeds-1
# in one process), device=auto (auto | cpu | cuda | cuda:N),
# threads=0 (torch's default; 1 per job in a multirun), resume=null (a run directory to continue).
defaults:
  - schema/top@_here_
  - algo: lectr
  - env: hallway
  - logger: csv
  - budget: default
  - _self_

hydra:
  run:
    dir: ${dectl_run_dir:${resume},outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  output_subdir: ${dectl_output_subdir:${resume}}
  job:
    chdir: false
