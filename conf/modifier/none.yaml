# @package _global_
# No preset: the motion and modifier keys of obstacles.yaml apply as written.
