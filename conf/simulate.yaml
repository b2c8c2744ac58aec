# geods simulate run=<franka_demos train run> controller=operational_space|qp_ik|qp_id
#   operational_space and qp_ik track a first-order run, qp_id a second-order run.
defaults:
  - deploy: robot          # the deployed form (conf/deploy/robot.yaml: the authors' robot values; deploy=none: plain)
  - hydra: geods
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none
  - _self_

run: ???
controller: operational_space
scenario: nominal          # nominal | push (external force impulse mid-motion) | obstacle (sphere on the path)
protocol: geods            # geods: settings tuned for the simulated arm | paper: the authors' settings
demos: test                # test: the run's 3 test demonstrations | all: all 7
deformation:               # scenario=obstacle: Gaussian bump at the obstacle, psi_hat = psi + weight * k
  weight: 0.3              # eta, the bump's height (larger: more clearance, more torque)
  epsilon: 0.5
  margin: 0.05
sim:                       # SimulateSettings keys (geods_cli/robot/settings.py); null: the protocol's value (geods: the
                           # dataclass defaults, paper: SimulateSettings.paper); every key typed and checked as declared there
  timeout: null            # s allowed for the learned phase
  approach_timeout: null   # s allowed for the approach; the joint approach gets its planned duration + this
  start: null              # home (geods) | demo (recorded joints) | middle (of the joint ranges; paper)
  approach: null           # joint (geods: min-jerk joint path to an IK goal, tool down; an unreachable start is
                           # refused before anything runs) | linear (paper: the authors' linear task-space DS)
  approach_joint_speed: null  # rad/s joint speed cap of the joint approach
  task_offset: null        # m, task shift in simulation (null: the dataset's meta.sim_task_offset, else none)
  approach_gain: null      # 1/s of the linear approach DS
  approach_speed: null     # m/s cap of the linear approach
  switch_distance: null    # m, hand-over to the learned DS
  switch_speed: null       # m/s
  tolerance: null          # m, convergence distance to the attractor
  settle_speed: null       # m/s
  dtw_points: null         # arc-length subsampling before DTW
  record_hz: null          # saved time series rate
  figures: null            # write figures
  frames: null             # rendered PNG frames per episode
  progress: null           # progress bar on stderr
  push: {force: null, start: null, duration: null, recovery_distance: null}  # N, s, s, m
  obstacle: {center: null, radius: null}   # DS coordinates (null centre: middle of the first test demo), m
  # deeper keys with a +: +sim.controller.qp_ik.slack_weight=100 +sim.world.time_step=0.002
run_dir: null
name: ""
