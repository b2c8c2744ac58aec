# docs/design.md §4: the settings behind the paper's tables.
lr: 0.01
weight_decay: 1.0e-6       # the paper's only regulariser (lambda |w|^2)
max_epochs: 5000           # full-batch iterations
tol: 1.0e-10               # stop when |loss_k - loss_{k-1}| <= tol ...
tol_patience: 5            # ... for this many consecutive iterations
plateau_factor: 0.5
plateau_patience: 200
plateau_threshold: 1.0e-3  # relative
dtype: float32
checkpoint_every: 500
divergence_factor: 1.0e6   # loss above factor x initial loss (or NaN) stops training
grad_clip: null            # max gradient norm, null: off
threads: null              # torch threads, null: torch default
keep_best: false           # true: return the iterate with the lowest training loss, not the last one
                           # (the authors' code returns the last; Adam's loss spikes can end on one)
stall_window: null         # W: stop when the lowest loss improved by less than stall_improvement over the last W
stall_improvement: 0.05    # iterations (a fraction); null: off, the paper's budget (max_epochs or tol)
compile: false             # true: torch.compile the loss and backward (equal within float32 rounding; cached on disk;
                           # eager with a warning where no compiler works)
warm_start: false          # true: a second order without init_from first fits the first-order flow on the same psi and
                           # K (these settings), then starts from it (the paper's incremental learning in one run)
