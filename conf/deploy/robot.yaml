# The authors' deployed form on the Franka robot (geods simulate's default), in absolute units (m, s):
# the printed directional term with lambda 15 (their QP-ID runs) and the attractor pull for the first order.
defaults:
  - default
  - _self_
pull:
  weight: 1.0              # 1/s
  tau: 50.0                # 1/m^2 (fades over ~15-30 cm)
directional:
  strength: 15.0           # m/s^2
  energy_cap: null
  descent_budget: null
  speed_scale: null
  gate_at_rest: null
  clamp: 0.05              # m/s: below this |v|, v/|v| is scaled down (no kick at rest)
  reference_clamp: 1.0e-12
