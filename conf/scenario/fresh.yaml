# @package _global_
# Nothing to teach: every agent starts fresh on the session's task (the earlier main job; docs/SPEC.md §3.5).
algo:
  knowledge: none
