# LASA handwriting benchmark (not in the paper): all 30 shapes, EF / first / second / latent first order,
# 3 seeds (each a fresh 4/3 split), the evaluation metrics in mm, and the CONDOR-style grid
# stability check. Trained in centimetres (length_scale 0.1): see geods_cli/lasa/experiment.py.
defaults:
  - /deploy/directional@deploy.directional: default   # the deployed column's settings (the deploy group's)
  - _self_
name: lasa
description: "LASA benchmark: 30 shapes x 3 seeds, trained in cm, metrics in mm"
lasa:
  shapes: []               # empty: all 30 (geods datasets | grep lasa)
  length_scale: 0.1        # training units = 0.1 x mm (cm)
methods:
  euclideanizing_flow: [model=euclideanizing_flow]
  first_order: [model=first_order]
  second_order: [model=second_order, data.settle_tail=0.05]   # the recordings stop while moving: the last 5 % of each
                           # training path retimed to come to rest (geods_cli.data.preprocess.settle_tail)
  latent_first_order: [model=latent_first_order]   # the first order in learned coordinates (dynamics/latent.py)
reps: 3
splits: random            # random: rep r's split drawn from seed seed_offset + r; exhaustive: rep r = the r-th of all C(7, 4) = 35 train sets
seed_offset: 0
only_rows: []             # a subset of the rows (empty: all); finished jobs stay reusable
only_methods: []          # a subset of the methods (empty: all)
common: [train=paper, train.threads=1, train.compile=true]   # compiled: equal to eager within float32 rounding,
                                                          # the 5000 iterations repay the compile (cached on disk)
evaluate: true
eval_dt: 0.01
eval_horizon: 20.0         # LASA demonstrations last 2-8 s
test_mse: false
stability:
  enabled: true
  grid: 10                 # 10 x 10 starts
  margin: 0.3              # over the bounding box enlarged by 30 %
  tol: 0.01                # fail: final distance > 1 % of the data's extent (largest box side)
  horizon: 300.0           # s from each start (2nd order from rest; demos last 2-8 s)
  dt: 0.002                # the fixed step (method=fixed: semi-implicit Euler at 0.01 blows up where psi is steep);
                           # the adaptive integrator's first step
  method: null             # null: adaptive (Dormand-Prince 5(4) under error control, certified arrivals out early;
                           # geods_cli/stability.py) | fixed: Euler (1st) / semi-implicit Euler (2nd) at dt | rk4
recovery:
  retries: 2
  lr_factor: 0.5
  grad_clip: 1.0
  soft_factor: 1.0
  regression_factor: 10.0   # final loss > 10 x the run's lowest (a blow-up that stayed up) counts as diverged
deploy:                    # a column without training: 2nd order + directional dissipation toward the 1st-order
  enabled: true            # model of the same split (the paper's deployment; geods_cli/lasa/deploy.py)
  label: second_order_dd
  base: second_order
  reference: first_order
                           # directional: the deployed form's settings (conf/deploy/directional/default.yaml, composed
                           # in above: lambda 20, energy cap 0.25, descent budget 1, speed scale 0.1, the pull gate)
  eval_substeps: 5         # the column's test rollouts in k steps per eval_dt sample (dt 0.002, the grid's step; samples
                           # still every eval_dt); 1: the authors' step
speed_floor:               # a column without training: the 1st-order model reparametrised in time, never slower
  enabled: true            # than floor x |K(x - x*)| (same paths, same Lyapunov function; geods_cli/lasa/deploy.py)
  label: first_order_sf
  base: first_order
  floor: null              # rho; null: the deploy group's speed_floor (0.02). Where the trained flow is faster it is
                           # unchanged
followup:                  # after the sweep: each listed method's failed grid starts again, to a longer horizon,
  horizon: 3000.0          # to tell slow from stuck (geods_cli/lasa/followup.py); null: off
  methods: [first_order, second_order_dd, first_order_sf]   # empty: all; the plain 2nd order is left out (most of its
                           # starts stall, so its re-run is long); the headline count stays the one at stability.horizon
refine:                    # after the sweep: each listed method's failed grid starts again over stability.horizon with a
  dt: 0.0005               # finer step, to tell the system's failures from the integrator's (semi-implicit Euler at 0.002
  methods: [second_order_dd]   # can blow up on a steep psi)
exact:                     # after the sweep: each listed method's failed grid starts again through its exact, closed-form
  methods: [euclideanizing_flow]   # flow (EF: the latent solution mapped back through its inverse; no step), over
                           # stability.horizon: what still fails is the model's, the rest the step's. Empty: off
