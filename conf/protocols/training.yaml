# The paper's "Training results": final loss and epochs come from the evaluation runs
# (evaluation.yaml); seconds per epoch are also measured side by side in one process (below),
# interleaving the methods so that a load change on the machine hits them alike: the EF / first
# and EF / second ratios of the table come from this measurement (paper: 5.7x and 1.5x).
enabled: true
dataset: arm2_demo1        # row a, split seed 0, 4 x 1000 points
methods:
  euclideanizing_flow: [model=euclideanizing_flow]
  first_order: [model=first_order]
  second_order: [model=second_order]
common: [train=paper]
steps: 10                  # timed steps per method per round
rounds: 7
warmup: 3
threads: 1                 # torch threads during the measurement (as in the protocol jobs)
