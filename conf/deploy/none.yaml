# The trained field as it is, with no deployed term (deploy=none).
defaults:
  - default
  - _self_
form: none
