# geods evaluate run=<train run dir> [eval.convention=paper_text]
defaults:
  - eval: default
  - deploy: default
  - hydra: geods
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none
  - _self_
run: ???                   # the train run directory to evaluate
run_dir: null              # null: runs/evaluate/<timestamp>_<train run name>
name: ""
