# One job of a table sweep (geods reproduce / geods lasa launch these through Hydra multirun):
#   python -m geods_cli.tables.sweep plan=runs/tables/<stamp>/plan.json index=3
defaults:
  - hydra: geods
  - override hydra/job_logging: none      # leave logging alone: each run logs to its log.txt
  - override hydra/hydra_logging: none
  - _self_

plan: ???                  # plan.json written by geods reproduce / geods lasa
index: 0                   # which job of the plan
threads: 1                 # torch threads per job (one job per core with the joblib launcher)
