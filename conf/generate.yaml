# geods generate dataset=arm2_demo1 | dataset=arm2_random seed=3
defaults:
  - hydra: geods
  - override hydra/job_logging: disabled
  - override hydra/hydra_logging: disabled
  - _self_

dataset: arm2_reference
seed: 0                    # arm2_random only
root: datasets
overwrite: false
