# Euclideanizing Flows baseline (Rana et al. 2020) as in the paper's comparison (docs/design.md §5):
#   xdot = -J_phi(x)^-1 (phi(x) - phi(x*)),  phi = 10 affine coupling layers with
#   random-Fourier-feature scale/translation networks, identity at initialisation.
# Trained with the method's own optimiser (conf/train/paper.yaml: Adam 1e-2, wd 1e-6, MSE).
kind: euclideanizing_flow
variant: paper             # paper | rana (see euclideanizing_flow_rana.yaml)
n_layers: 10
n_features: 200
lengthscale: 1.5
