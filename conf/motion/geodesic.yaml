# @package _global_
# The geodesic flow (no potential): deflected by the obstacle, or captured when it passes close to the
# source; the starts need a speed (0.3 toward x*).
motion: geodesic
starts:
  speed: 0.3
