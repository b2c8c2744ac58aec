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
sim:                       # SimulateSettings fields (geods_cli/robot/settings.py); null: the protocol's value
  timeout: null            # s allowed for the learned phase (geods 30, paper 40)
  approach_timeout: null   # s allowed for the approach (10); the joint approach gets its planned duration + this
  start: null              # home (geods) | demo (recorded joints) | middle (of the joint ranges; paper)
  approach: null           # joint (geods: min-jerk joint path to an IK goal, tool down; an unreachable start is
                           # refused before anything runs) | linear (paper: the authors' linear task-space DS)
  approach_joint_speed: null  # rad/s joint speed cap of the joint approach (0.5)
  task_offset: null        # m, task shift in simulation (the dataset's meta.sim_task_offset, else [0, 0, 0])
  approach_gain: null      # 1/s of the linear approach DS (geods 2)
  approach_speed: null     # m/s cap of the linear approach (0.25)
  switch_distance: null    # m, hand-over to the learned DS (geods 0.005, paper 0.05 / 0.01 qp_ik)
  switch_speed: null       # m/s (0.01)
  tolerance: null          # m, convergence distance to the attractor (geods 0.002, paper 0.05)
  settle_speed: null       # m/s (geods 0.001, paper any)
  dtw_points: null         # arc-length subsampling before DTW (1000)
  record_hz: null          # saved time series rate (100)
  figures: null            # write figures (true)
  frames: null             # rendered PNG frames per episode (0)
  progress: null           # progress bar on stderr (true)
  push: {force: null, start: null, duration: null, recovery_distance: null}  # N, s, s, m
  obstacle: {center: null, radius: null}   # DS coordinates (null centre: middle of the first test demo), m
  # deeper fields with a +: +sim.controller.qp_ik.slack_weight=100 +sim.world.time_step=0.002
run_dir: null
name: ""
