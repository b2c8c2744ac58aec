# @package _global_
# Directional and exponential dissipation for a trained second-order field (authors' values):
#   geods obstacles field=<second-order run> modifier=dissipation dissipation.reference=<first-order run>
dissipation:
  directional: 20.0
  in_metric: false          # true: the term inside G^-1 (the authors' code; keeps V-dot <= 0)
  norm: euclidean           # metric: unit vectors in the metric G, added as printed (keeps V-dot <= 0 too)
  speed_scale: null         # eps (data units/s): x'/sqrt(|x'|^2 + eps^2), no stiction at rest; null: x'/|x'| as printed
  gate_at_rest: null        # x speed_scale: the gate's speed; near rest x* is then the only equilibrium
  gate_mode: push           # push: the push along f1 less its uphill part along K(x - x*) | pull: the pull against f1 at rest capped at half the push
  exponential: 150.0
  exponential_tau: 50.0
