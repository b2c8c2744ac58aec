# A tiny budget for smoke tests and `PROFILE=quick`.
defaults:
  - paper
  - _self_
max_epochs: 200
checkpoint_every: 100
