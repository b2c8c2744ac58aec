# geods obstacles [obstacle=ball|semicircle|horseshoe|square|custom|arm2_demo] [motion=...] [key=value ...]
# geods obstacles suite=all [arm2_run=<train run dir>]     (the scenario table of the paper's claims)
# Composed by Hydra in the CLI; geods_cli.obstacles.task validates it (settings_from_dict). The
# values below are the base; the motion and obstacle presets (conf/motion/, conf/obstacle/) apply over
# them, in that order, so that an obstacle's working settings (kernels, damping, horizon) win; the
# suite is built from the same presets. `field` is `flat` or a trained run directory (field=runs/train/<id>).
defaults:
  - hydra: geods
  - _self_
  - motion: first        # first | second_static | second_velocity | geodesic | hybrid (conf/motion/)
  - obstacle: ball       # ball | semicircle | horseshoe | square | custom | arm2_demo (conf/obstacle/)
  - modifier: none       # none | dissipation | bump: presets for a trained field, applied last
  - deploy: default      # a trained field's deployed form (conf/deploy/; deploy=none: as trained; flat fields: unaffected)
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none

run_dir: null            # null: runs/obstacles/<timestamp>_<name>
suite: null              # null: one scenario; all (or a list of names): the suite of geods_cli.obstacles.suite
arm2_run: null           # trained arm2_demo1 run for the suite's learned-field rows
docs_dir: null           # with suite: rewrite the results page <docs_dir>/obstacles.md (make obstacles: docs/results)

name: scenario
seed: 0
field: flat
motion: first            # set by the motion preset above (motion=<name>)
method: direct           # direct (ψ̂ = ψ + Σ η k) | classical (ambient obstacle metric)

flat:                    # the hand-made base field of field=flat
  dim: 2
  stiffness: 1.0         # K = s·I
  damping: null          # D = s·I; null: critical, 2√K
  damping_mode: euclidean  # euclidean (authors' code, their obstacle figures) | riemannian (Theorem 1)
  attractor: [0.0, 0.0]

kernel:
  type: gaussian         # gaussian | bump (compact support)
  weight: 2.0            # η: kernel height on the graph component
  epsilon: 0.5           # kernel value at the (scaled) disc radius: σ = sqrt(−r²/(2 ln ε))
  radius_scale: 1.0
  support_scale: 2.0     # bump support = support_scale × disc radius

gate:                    # velocity-dependent deformation (second_velocity, hybrid)
  tau: 50.0
  cos_ref: 0.0           # θ_ref = π/2

hybrid:                  # S = 1/(1 + exp(τ (ψ̄_S/η − level)))
  tau: 1000.0
  level: 0.005
  cos_ref: 0.5           # approach cone of the switch (null: the deformation's gates)

dissipation:
  directional: 0.0       # λ_dir (authors 20; robot 15); needs `reference`
  reference: null        # first-order run directory
  exponential: 0.0       # λ_exp (authors 150)
  exponential_tau: 50.0

bump:
  enabled: false
  radius: 0.5
  neighbours: 1
  max_points: 4000

starts:
  kind: ring             # ring | grid | demos | list
  count: 32
  radius: 0.5
  half_angle: 30.0
  lower: [-1.0, -1.0]
  upper: [1.0, 1.0]
  points: null
  jitter: 0.0
  speed: 0.0
  exclude_angle: 2.0

rollout:
  dt: 0.01
  duration: 20.0
  method: semi_implicit

metrics:
  tolerance: 0.02
  stagnation_speed: 0.02
  stagnation_time: 1.0
  stagnation_distance: 0.05

plots:
  enabled: true
  formats: [png, pdf]
  resolution: 60
  lower: null
  upper: null
