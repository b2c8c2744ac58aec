# @package _global_
# Second order with the velocity-dependent deformation: the kernel acts only while the motion heads
# into it (gate S = 1/(1 + exp(tau (cos theta - cos_ref)))): avoids convex obstacles and reaches x*.
motion: second_velocity
gate:
  tau: 50.0
  cos_ref: 0.0           # theta_ref = pi/2
