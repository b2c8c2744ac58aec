# geods train — learn a DS from demonstrations. Example:
#   geods train dataset=arm2_demo1 model=second_order seed=3
defaults:
  - model: second_order
  - train: fast             # fast: stop when the loss stalls (seconds); paper: the tables' 5000-iteration budget
  - hydra: geods
  - _self_
  - experiment: null       # e.g. experiment=franka_first_order: conf/experiment/<name>.yaml, "# @package _global_", applied last
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none

dataset: arm2_demo1        # a registered name (arm2_demo1, lasa/Angle, franka_demos, ...) or a folder/CSV path
seed: 0                    # torch seed; also the split seed and the arm2_random seed unless set below
data:
  root: datasets           # where named datasets are generated/loaded
  n_points: 1000           # arc-length subsampling per demonstration (docs/design.md §4)
  n_train: 4               # demonstrations used for training; the rest are the test set
  split_seed: null         # null: use `seed`
  split_index: null        # k: train on the k-th of the C(n, n_train) train sets in lexicographic order (0..34 for
                           # 4 of 7; seed then only seeds the model); null: the seeded random split
  dataset_seed: null       # seed of arm2_random (null: use `seed`)
  dt: null                 # sampling period for headerless CSV import
  settle_tail: 0.0         # share of each training demonstration's path, at its end, retimed to come to rest there
                           # (geods_cli.data.preprocess.settle_tail; LASA recordings stop while moving); 0: off
  end_spread_warning: 0.1  # warn when the demonstrations' end points lie farther apart than this share of the data's
                           # extent: each is shifted to end at one attractor (geods_cli.data.preprocess.preprocess)
  timing: auto             # auto: retime the demonstrations when they pause (human-timed kinesthetic recordings:
                           # slow start and corners), else keep them | recorded | retimed. Retimed: the same path at the
                           # speed min(retime_gain d, retime_speed), d the distance to its end (docs/design.md §4.1)
  retime_gain: 1.0         # 1/s
  retime_speed: null       # null: 0.9 x the median of the demonstrations' peak speeds
  length_scale: null       # manifold models train on positions x length_scale (null: auto, a power of ten bringing
                           # the data's extent into [0.1, 10], e.g. LASA mm -> cm); the saved model is in data units
init_from: null            # a first-order train run: start second order from its psi and K (incremental learning)
resume: null               # an interrupted train run to continue (same result as an uninterrupted run)
run_dir: null              # null: runs/train/<timestamp>_<dataset>_<model>_s<seed>
name: ""                   # optional tag appended to the run directory name
