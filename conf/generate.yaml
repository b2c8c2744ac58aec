# geods generate dataset=arm2_demo1 | dataset=arm2_random seed=3
defaults:
  - hydra: geods
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none
  - _self_

dataset: arm2_reference
seed: 0                    # arm2_random only
root: datasets
overwrite: false
