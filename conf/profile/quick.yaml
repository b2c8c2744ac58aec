# @package _global_
# PROFILE=quick: the same pipeline on tiny budgets (a few minutes on 2 cores); its jobs have
# their own settings hash, so they never mix with full-profile results.
defaults:
  - override /experiment@evaluation: evaluation_quick
  - override /experiment@ablation: ablation_quick
  - override /experiment@lasa: lasa_quick
  - override /experiment@training: training_quick
profile: quick
