# @package _global_
# A convex ball (one disc) of radius 0.1 between the starts and the attractor; the default kernel
# (weight 2, value 0.5 at the radius) and the 20 s horizon of obstacles.yaml.
obstacle:
  shape: ball
  center: [-0.5, 0.0]
  radius: 0.1
