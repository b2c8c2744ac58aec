# The default training (geods_cli.config.TrainSettings' defaults, which a test keeps equal): the paper's
# optimiser, stopped when the loss no longer improves: the lowest loss improved by less than 5 % over
# the last 100 iterations (geods_cli.training.stalled), returning the lowest-loss iterate (keep_best: a
# stall-stopped run's last iterate can sit on one of Adam's loss spikes). A second order without
# init_from first fits the first-order flow on the same psi and K (warm_start): from scratch its loss
# stalls before its rollouts are right. Measurements behind these choices: docs/findings.md §7.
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
loss: mse                  # mse | smooth_l1, on velocities (accelerations for a second order)
grad_clip: null            # max gradient norm, null: off
threads: null              # torch threads, null: torch default
keep_best: true            # false: the last iterate; true: return the iterate with the lowest training loss, not the last one
                           # (the authors' code returns the last; Adam's loss spikes can end on one)
stall_window: 100          # W: stop when the lowest loss improved by less than stall_improvement over the last W
stall_improvement: 0.05    # iterations (a fraction); null: off, the paper's budget (max_epochs or tol)
compile: false             # true: torch.compile the loss and backward (equal within float32 rounding; cached on disk;
                           # eager with a warning where no compiler works)
warm_start: true           # true: a second order without init_from first fits the first-order flow on the same psi and
                           # K (these settings), then starts from it (the paper's incremental learning in one run)
