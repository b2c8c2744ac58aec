# @package _global_
# The outline of a square of side 0.2 as 40 discs of radius 0.03.
obstacle:
  shape: square
  center: [-0.5, 0.0]
  size: 0.2
  radius: 0.03
  points: 40
