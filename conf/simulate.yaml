# geods simulate run=<franka_demos train run> controller=operational_space|qp_ik|qp_id
#   operational_space and qp_ik track a first-order run, qp_id a second-order run.
defaults:
  - hydra: geods
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

run: ???
controller: operational_space
scenario: nominal          # nominal | push (external force impulse mid-motion) | obstacle (sphere on the path)
protocol: geods            # geods: settings tuned for the simulated arm | paper: the authors' settings
demos: test                # test: the run's 3 test demonstrations | all: all 7
deformation:               # scenario=obstacle: Gaussian bump at the obstacle, psi_hat = psi + weight * k
  weight: 1.0
  epsilon: 0.5
  margin: 0.05
sim: {}                    # any SimulateSettings field, e.g. sim.timeout=40 sim.push.force=[0,30,0]
run_dir: null
name: ""
