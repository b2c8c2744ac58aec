# docs/design.md §4: the settings behind the paper's tables, the default training (fast) with no stall
# rule (the full budget, max_epochs or tol), the last iterate, and no warm start.
defaults:
  - fast
  - _self_
stall_window: null
keep_best: false
warm_start: false
