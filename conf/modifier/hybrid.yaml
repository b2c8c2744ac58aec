# @package _global_
# Hybrid geodesic/harmonic motion for concave obstacles, as in the scenario suite:
#   geods obstacles obstacle=semicircle modifier=hybrid
# ε = 0.85: each kernel is steepest outside its disc (σ ≈ 1.24 r), so a geodesic that climbs the
# ridge head-on lingers in front of the obstacle instead of inside it. Weight 4: the overlapping
# kernels make a ridge (and a dome over the cavity) high enough that the geodesic phase slides off
# it instead of climbing over. RK4: semi-implicit Euler at dt = 0.01 is not converged on the
# ridge's steep flanks. 60 s: the slide off is slow (120 s for the horseshoe; the suite's times:
# docs/results/obstacles.md).
motion: hybrid
kernel:
  weight: 4.0
  epsilon: 0.85
flat:
  damping: 1.0           # under-damped, so the motion keeps the speed the geodesic phase lives on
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
