# @package _global_
# Hybrid geodesic/harmonic motion for concave obstacles: geodesic while the motion heads into the
# deformation (switch S = 1/(1 + exp(tau (psi_S/eta - level))) within the approach cone cos_ref), harmonic
# elsewhere. RK4: semi-implicit Euler at dt = 0.01 is not converged on the ridge's steep flanks. 60 s:
# the slide off a cavity's mouth is slow (the concave obstacle presets set their own horizon).
motion: hybrid
gate:
  tau: 50.0
  cos_ref: 0.0
hybrid:
  tau: 1000.0
  level: 0.005
  cos_ref: 0.5
rollout:
  method: rk4
  duration: 60.0
