# @package _global_
# Explicit discs: override centers/radii, e.g. obstacle.centers=[[-0.5,0.1],[-0.3,-0.2]] obstacle.radii=[0.1,0.05]
obstacle:
  shape: custom
  centers: [[-0.5, 0.0]]
  radii: [0.1]
