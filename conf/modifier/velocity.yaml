# @package _global_
# Second order with the velocity-dependent deformation (avoids convex obstacles, reaches x*).
motion: second_velocity
gate:
  tau: 50.0
  cos_ref: 0.0
