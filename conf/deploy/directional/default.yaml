# Directional dissipation of a second order toward its first-order model f1,
#   x'' = f(x, x') - strength (x'/|x'| - f1/|f1|)  with the options of geods_cli.config.DirectionalSpec,
# each scale relative to the training data (the LASA table's deployed column: x* the only equilibrium at rest,
# V + kappa phi1 a Lyapunov function). These are DirectionalSpec's defaults (a test keeps them equal).
strength: 20.0           # lambda_dir (authors: 20 in simulation, 15 on the robot); 0: off
in_metric: false         # true: inside G^-1 (the authors' code)
norm: euclidean          # euclidean (printed) | metric: unit vectors in G
energy_cap: 0.25         # x the data's largest energy V: above it the term may not raise V; null: off
energy_floor: null       # x the same: below it the term may not raise V either; null: off
descent_budget: 1.0      # kappa x (data's largest V / f1's largest potential): V + kappa phi1 never rises; null: off
speed_scale: 0.1         # x the data's median speed: eps of v/sqrt(|v|^2 + eps^2); null: v/|v| as printed
gate_at_rest: 1.0        # x speed_scale: at rest the pull against f1 capped (x* the only equilibrium); null: off
gate_mode: pull          # pull | push (the push less its uphill part at rest)
clamp: 1.0e-09           # |v| below it is clamped in v/max(|v|, clamp) (data units/s)
reference_clamp: null    # |f1| below it is clamped (null: clamp)
