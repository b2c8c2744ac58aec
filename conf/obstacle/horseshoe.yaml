# @package _global_
# 50 discs of radius 0.05 on a ±135° arc of radius 0.2; the cavity opens away from the attractor.
# The semicircle's kernels and damping (see semicircle.yaml), a 120 s horizon (the deeper cavity takes
# longer to slide out of) and, for the hybrid motion, the switch level 0.02.
obstacle:
  shape: horseshoe
  center: [-0.6, 0.0]
  size: 0.2
  radius: 0.05
  points: 50
  span: 135.0
  facing: attractor
kernel:
  weight: 4.0
  epsilon: 0.85
flat:
  damping: 1.0
hybrid:
  level: 0.02
rollout:
  duration: 120.0
