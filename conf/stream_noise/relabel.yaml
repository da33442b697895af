# @package _global_
# C12 domain shift "relabel" (docs/SPEC.md §3.9): trained on the mild noise, tested on the systematic one (the
# lighting makes class m look like m+1) — no labelled test-domain frames reach any filter.
env:
  train: {accuracy: 0.6, systematic: 0.0, concentration: 4.0}
  shift: true
  test: {accuracy: 0.3, systematic: 0.8, concentration: 4.0}
