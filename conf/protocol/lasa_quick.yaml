# PROFILE=quick twin of lasa.yaml: two shapes, one seed, tiny budgets, a coarse stability grid.
name: lasa_quick
description: "smoke run of the LASA benchmark"
lasa:
  shapes: [Angle, Sshape]
  length_scale: 0.1
methods:
  euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
  first_order: [model=first_order, "model.psi.hidden=[16,16]"]
  second_order: [model=second_order, "model.psi.hidden=[16,16]", data.settle_tail=0.05]
reps: 1
splits: random            # random: rep r's split drawn from seed seed_offset + r; exhaustive: rep r = the r-th of all C(7, 4) = 35 train sets
seed_offset: 0
only_rows: []             # a subset of the rows (empty: all); finished jobs stay reusable
only_methods: []          # a subset of the methods (empty: all)
common: [train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100, train.threads=1]
evaluate: true
eval_dt: 0.02
eval_horizon: 10.0
test_mse: false
stability:
  enabled: true
  grid: 4
  margin: 0.3
  tol: 0.01
  horizon: 20.0
  dt: 0.02
  method: null             # integrator of the grid rollouts: null = Euler (1st) / semi-implicit Euler (2nd); rk4
recovery:
  retries: 1
  lr_factor: 0.5
  grad_clip: 1.0
  soft_factor: 1.0
  regression_factor: 10.0   # final loss > 10 x the run's lowest (a blow-up that stayed up) counts as diverged
deploy:
  enabled: true
  label: second_order_dd
  base: second_order
  reference: first_order
  directional: 20.0
  in_metric: false
  norm: euclidean
  energy_cap: 0.25
  energy_floor: null
  descent_budget: 1.0
  speed_scale: 0.1
  gate_at_rest: 1.0
  gate_mode: pull
  eval_substeps: 5
speed_floor:
  enabled: true
  label: first_order_sf
  base: first_order
  floor: 0.1
followup:
  horizon: 60.0
  methods: []
refine:
  dt: 0.005
  methods: [second_order_dd]
exact:
  methods: [euclideanizing_flow]
