# @package _global_
# Teaching between learners of the same kind (the default team, in the default knowledge scenario).
