# Classification filters on classifier output streams, HBNI among them (docs/SPEC.md §3.9); runs on
# env=classifier_streams. Options and defaults: HBNIFilteringConfig in algorithms/perception/filtering.py
# (algo.filters, algo.objects, algo.train_objects, algo.hbni.pooling, algo.sampler.burn_in, ...).
defaults:
  - /schema/algo/hbni_filtering@_here_
  - _self_
