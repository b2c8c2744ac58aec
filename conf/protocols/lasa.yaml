# LASA handwriting benchmark (not in the paper): all 30 shapes, EF / first / second order,
# 3 seeds (each a fresh 4/3 split), the evaluation metrics in mm, and the CONDOR-style grid
# stability check. Trained in centimetres (length_scale 0.1): see geods_cli/lasa/experiment.py.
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
reps: 3
splits: random            # random: rep r's split drawn from seed seed_offset + r; exhaustive: rep r = the r-th of all C(7, 4) = 35 train sets
seed_offset: 0
only_rows: []             # a subset of the rows (empty: all); finished jobs stay reusable
only_methods: []          # a subset of the methods (empty: all)
common: [train=paper, train.threads=1]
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
  dt: 0.002                # semi-implicit Euler at 0.01 blows up where psi is steep
  method: null             # integrator of the grid rollouts: null = Euler (1st) / semi-implicit Euler (2nd); rk4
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
  directional: 20.0        # lambda_dir (authors: 20 in simulation, 15 on the robot)
  in_metric: false         # true: inside G^-1 (the authors' code; keeps V-dot <= 0, but the push along a steep
                           # grad psi is divided by 1 + |grad psi|^2); false: as printed
  norm: euclidean          # metric: unit vectors in the metric G, added as printed (dissipative too)
  energy_cap: 0.25         # x the training data's largest energy V: above it the term may not raise V (no pumping to a
                           # blow-up; null: off)
  energy_floor: null       # x the same: below it the term may not raise V either, so {V <= floor} is a region of
                           # attraction of x* (no cycle through it; geods_cli/dynamics/deployed.py); null: off
  descent_budget: 1.0      # kappa x (the data's largest V / the 1st order's largest potential phi1 on the data): the term's
                           # power at most kappa x the rate phi1 falls, so V + kappa phi1 is a Lyapunov function (no cycle,
                           # no blow-up); null: off
  speed_scale: 0.1         # x the training data's median speed: eps of the smoothed x'/sqrt(|x'|^2 + eps^2); null: x'/|x'|
                           # as printed, whose friction holds a start at rest where the 2nd order's pull opposes f1
  gate_at_rest: 1.0        # x speed_scale: the gate's speed (null: off). With gate_mode pull, x* is the only equilibrium of
                           # the deployed system; where test rollouts leave the data they follow f1
  gate_mode: pull          # pull: the 2nd order's pull at rest capped at half the push where it opposes f1 (the push whole) |
                           # push: the push less its uphill part along K(x - x*) where a state at rest could balance it
                           # (slows the final approach where the pull is weak)
  eval_substeps: 5         # the column's test rollouts in k steps per eval_dt sample (dt 0.002, the grid's step; samples
                           # still every eval_dt); 1: the authors' step
speed_floor:               # a column without training: the 1st-order model reparametrised in time, never slower
  enabled: true            # than floor x |K(x - x*)| (same paths, same Lyapunov function; geods_cli/lasa/deploy.py)
  label: first_order_sf
  base: first_order
  floor: 0.02              # rho; where the trained flow is faster it is unchanged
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
