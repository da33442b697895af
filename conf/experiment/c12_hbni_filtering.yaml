# @package _global_
# Claim C12 (docs/SPEC.md §4; thesis Figs 3-2 to 3-6): HBNI filters classifier output streams accurately where
# noise-agnostic filtering fails. Every filter of algo=hbni_filtering on 3-class streams of N = 1…50 frames, 10 seeds
# × 1,000 test objects per noise level (conf/stream_noise/*.yaml: two levels and two domain shifts), 60 labelled
# objects × 5 frames per seed for the filters that learn.
#   python experiments/run.py -m +experiment=c12_hbni_filtering
#   python experiments/report.py outputs/multirun/<date>/<time> --metric error_hbni --also error_ssbf error_oracle
defaults:
  - /stream_noise: mild
  - override /algo: hbni_filtering
  - override /env: classifier_streams

seeds: 10
env:
  classes: 3
  frames: 50
algo:
  objects: 1000

hydra:
  sweeper:
    params:
      stream_noise: mild,systematic,blur,relabel
