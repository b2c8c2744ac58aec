# geods reproduce — the paper's tables under runs/tables/<timestamp>/ (Markdown, LaTeX, CSV, figures).
#   geods reproduce                          # full profile (the paper's budgets; its cost: see the README)
#   geods reproduce profile=quick            # the same pipeline on tiny budgets (minutes)
#   geods reproduce tables=[evaluation] evaluation.reps=3 sweep.n_jobs=4
#   geods reproduce sweep.launcher=slurm     # conf/hydra/launcher/slurm.yaml (pip install hydra-submitit-launcher)
# Finished jobs under jobs_dir are reused: rerunning an interrupted reproduction continues it.
defaults:
  - protocols@evaluation: evaluation      # rows a-f x EF/1st/2nd x 5 reps (also the training table's runs)
  - protocols@ablation: ablation          # second order, layers x width, K and D spherical and fixed
  - protocols@lasa: lasa                  # used by tables=[lasa] (geods lasa)
  - protocols@training: training          # side-by-side seconds/epoch of the training table
  - hydra: geods
  - _self_
  - profile: full                          # full | quick (profile/quick.yaml: one overlay over all of the above)
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none

tables: [evaluation, training, ablation, obstacles, robot]   # any of evaluation, training, ablation, obstacles, robot,
                                                      # lasa, lasa_defaults, grid_check
obstacles:                 # the obstacle scenarios (geods obstacles suite=all) over flat fields and a learned arm2 field
  arm2_run: null           # a first-order arm2_demo1 train run; null: train one (geods train dataset=arm2_demo1 model=first_order)
  train: []                # overrides of that training
  overrides: []            # geods obstacles overrides over every entry's presets, e.g. [rollout.duration=10]
lasa_defaults:             # LASA with the default options: geods train dataset=lasa/<Shape> model=first_order + geods evaluate
  seed: 0
  shapes: []               # empty: all 30
  train: []                # overrides of every training (none: the defaults the page is about)
  evaluate: []             # overrides of every evaluation
robot:                     # geods simulate of the three controllers on the franka_demos test demonstrations (the robot table)
  first_run: null          # a first-order franka_demos train run; null: train one (conf/experiment/franka_first_order.yaml)
  second_run: null         # a second-order one; null: train one (franka_second_order.yaml, init_from the first)
  simulate_runs: []        # finished geods simulate runs: only the table from them (nothing trained or simulated)
  controllers: [operational_space, qp_ik, qp_id]
  scenarios: [nominal, push, obstacle]
  train: []                # overrides of both trainings
  simulate: []             # overrides of every geods simulate call, e.g. [sim.timeout=40]
grid_check:                # the grid check against a reference on every LASA shape (geods_cli/lasa/grid_agreement.py)
  seed: 0
  shapes: []               # empty: all 30
  train: []                # overrides of both trainings (geods train dataset=lasa/<Shape> model=... train=fast)
  grid: null               # grid, margin, tol, horizon, dt: null = the LASA protocol's (lasa.stability)
  margin: null
  tol: null
  horizon: null
  dt: 0.01                 # the fixed step of geods evaluate's check (eval.dt); the protocol's 0.002 is 5 x its cost
  accuracy: 1.0e-4         # the default check's tolerance, a share of the threshold
  reference_accuracy: 1.0e-7   # the reference's (the same integrator, every start to the horizon)
  reference_certified: [second_order_deployed]   # forms whose reference keeps the early exit (the arrival certificate):
                           # directional dissipation switches direction near x*, too fine for the tolerance to the horizon
sweep:
  launcher: joblib         # joblib (cores of this machine) | basic (sequential) | slurm | submitit_local | inline (no Hydra)
  n_jobs: 2                # joblib workers; each job trains with train.threads=1 (see the experiments)
  extra: []                # more Hydra overrides for the launcher, e.g. [hydra.launcher.partition=cpu]
  run: true                # false: train nothing, build the tables from the jobs finished so far (the rest marked missing)
  measure: true            # false: the LASA table's post-sweep measurements (deployed columns, grid re-runs) from the
                           # cache only, the rest left out and counted (a quick table of a stopped sweep: with run=false)
jobs_dir: runs/tables/jobs # one deterministic folder per (experiment, row, method, rep, settings hash)
out_dir: null              # null: runs/tables/<timestamp>[_<name>]
data_root: datasets        # generated datasets (arm2 sets, scaled LASA)
figures: true
figure_rep: 0              # LASA: repetition drawn in the streamline figures
docs_dir: null             # a folder (make reproduce-tables: docs/results): rewrite each table's results page there
name: ""
