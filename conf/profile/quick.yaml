# @package _global_
# PROFILE=quick: the same pipeline on tiny budgets (a smoke test of the whole pipeline); its jobs have
# their own settings hash, so they never mix with full-profile results.
defaults:
  - override /protocol@evaluation: evaluation_quick
  - override /protocol@ablation: ablation_quick
  - override /protocol@lasa: lasa_quick
  - override /protocol@training: training_quick
profile: quick
