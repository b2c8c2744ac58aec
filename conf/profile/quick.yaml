# @package _global_
# PROFILE=quick: the same pipeline on tiny budgets (a smoke test of the whole pipeline, not comparable
# with the paper); its jobs have their own settings hash, so they never mix with full-profile results.
# One overlay for every protocol: tiny models, few epochs, coarse rollouts.
defaults:
  - override /protocols/rows@evaluation.rows: arm2_quick   # rows a, b only

profile: quick

evaluation:
  name: evaluation_quick
  description: "smoke run of the evaluation protocol (not comparable with the paper)"
  methods:
    euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
    first_order: [model=first_order, "model.psi.hidden=[16,16]"]
    second_order: [model=second_order, "model.psi.hidden=[16,16]"]
    second_order_euclidean: [model=second_order, model.damping_mode=euclidean, "model.psi.hidden=[16,16]"]
  reps: 2
  common: &tiny_budget [train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100, train.threads=1]
  eval_dt: 0.02
  eval_horizon: 10.0
  recovery:
    retries: 1

training:
  methods:
    euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
    first_order: [model=first_order, "model.psi.hidden=[16,16]"]
    second_order: [model=second_order, "model.psi.hidden=[16,16]"]
  common: [train=quick, data.n_points=100]
  steps: 3
  rounds: 2
  warmup: 1

ablation:
  name: ablation_quick
  description: "smoke run of the ablation (not comparable with the paper)"
  grid:
    layers: [1, 2]
    widths: [8, 16]
  reps: 1
  common: [dataset=arm2_demo1, train=quick, train.max_epochs=40, train.checkpoint_every=20, data.n_points=100,
           train.threads=1]
  recovery:
    retries: 1

lasa:
  name: lasa_quick
  description: "smoke run of the LASA benchmark"
  lasa:
    shapes: [Angle, Sshape]
  methods:
    euclideanizing_flow: [model=euclideanizing_flow, model.n_layers=4, model.n_features=32]
    first_order: [model=first_order, "model.psi.hidden=[16,16]"]
    second_order: [model=second_order, "model.psi.hidden=[16,16]", data.settle_tail=0.05]
    latent_first_order: [model=latent_first_order, model.n_layers=2, model.n_features=16, "model.psi.hidden=[16,16]"]
  reps: 1
  common: *tiny_budget
  eval_dt: 0.02
  eval_horizon: 10.0
  stability:
    grid: 4
    horizon: 20.0
    dt: 0.02
  recovery:
    retries: 1
  speed_floor:
    floor: 0.1
  followup:
    horizon: 60.0
    methods: []
  refine:
    dt: 0.005

obstacles:
  train: [train=quick, train.max_epochs=40, data.n_points=100]
  overrides: [rollout.duration=5.0, starts.count=4, plots.enabled=false]

lasa_defaults:
  shapes: [Angle]
  train: [train.max_epochs=40, data.n_points=100]
  evaluate: [eval.check_horizon=20.0, eval.check_grid=4]

grid_check:                # two shapes, tiny trainings, a short horizon
  shapes: [Angle, Sshape]
  train: [train.max_epochs=40, data.n_points=100]
  horizon: 20.0
  dt: 0.01

robot:                     # tiny models, a fraction of a second of the learned phase: a smoke run of the pipeline
  scenarios: [nominal, obstacle]
  train: [train.max_epochs=20, data.n_points=100, "model.psi.hidden=[8]", train.checkpoint_every=20]
  simulate: [sim.timeout=0.3, sim.approach_timeout=4.0, sim.figures=false, sim.progress=false]
