# @package _global_
# Flatten a trained ψ beyond `radius` from its training positions (k = 1 nearest neighbour).
bump:
  enabled: true
  radius: 0.5
  neighbours: 1
