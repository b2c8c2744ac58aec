# @package hydra
# Shared Hydra settings: geods writes its own run directories (runs/<command>/...), so Hydra
# neither changes the working directory nor configures logging; multirun sweeps record their
# Hydra bookkeeping under runs/multirun/.
run:
  dir: runs/hydra/${now:%Y-%m-%d_%H-%M-%S}
sweep:
  dir: runs/multirun/${now:%Y-%m-%d_%H-%M-%S}
  subdir: ${hydra.job.num}
output_subdir: null
job:
  chdir: false
