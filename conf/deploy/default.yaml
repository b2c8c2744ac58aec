# The deployed form of a trained system (geods_cli.config.DeploySpec; geods_cli.deployment builds it):
# what evaluate's grid check, export, obstacles and the LASA table's deployed columns run. Each scale is
# relative to the training data; docs/design.md §2.6-2.7. These are DeploySpec's defaults (a test keeps
# them equal).
defaults:
  - directional: default   # a second order's steering toward its first-order model (conf/deploy/directional/)
  - _self_
form: auto                 # auto: the terms below | none: the trained field
speed_floor: 0.02          # first order: never slower than speed_floor |K(x - x*)| (the same paths)
pull:                      # first order: f(x) - weight exp(-tau |x - x*|^2)(x - x*) near x* (stable)
  weight: 0.0              # 1/s; 0: off
  tau: 50.0                # 1/length^2
reference: null            # a first-order train run to steer toward; null: the run's init_from, else its warm start's fit
