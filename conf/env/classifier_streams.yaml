# Sequential classification from classifier output streams (docs/SPEC.md §3.9): the synthetic perception streams of
# the macro-observation experiments. Options and defaults: ClassifierStreamsConfig in envs/classifier_streams.py
# (env.classes, env.frames, env.train.accuracy, env.train.systematic, env.shift, env.test.*, env.recorded, ...).
defaults:
  - /schema/env/classifier_streams@_here_
  - _self_
