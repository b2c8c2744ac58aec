# @package _global_
# PROFILE=quick: the same pipeline on tiny budgets (a smoke test of the whole pipeline); its jobs have
# their own settings hash, so they never mix with full-profile results.
defaults:
  - override /protocols@evaluation: evaluation_quick
  - override /protocols@ablation: ablation_quick
  - override /protocols@lasa: lasa_quick
  - override /protocols@training: training_quick
profile: quick
