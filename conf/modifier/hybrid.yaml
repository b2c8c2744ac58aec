# @package _global_
# Hybrid geodesic/harmonic motion for concave obstacles, as in the scenario suite:
#   geods obstacles obstacle=semicircle modifier=hybrid
motion: hybrid
kernel:
  weight: 2.0
  epsilon: 0.6
flat:
  damping: 1.0           # under-damped, so the motion carries into the cavity
gate:
  tau: 50.0
  cos_ref: 0.0
hybrid:
  tau: 1000.0
  level: 0.005
  cos_ref: 0.5
