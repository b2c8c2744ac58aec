# Rana et al.'s original Euclideanizing Flows: unit-norm latent gradient times a learned speed,
# lengthscale 0.45, data scaled to [-0.5, 0.5] inside the model; geods train then switches to
# their optimiser settings (Adam lr 1e-4, SmoothL1, gradient norm clipped at 1), whatever train=.
# Slow to converge at lr 1e-4: give it train.max_epochs well above the paper's 5000.
kind: euclideanizing_flow
variant: rana
n_layers: 10
n_features: 200
lengthscale: 0.45
