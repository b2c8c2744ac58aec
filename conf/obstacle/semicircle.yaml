# @package _global_
# 50 discs of radius 0.05 on a ±90° arc of radius 0.2; the cavity opens away from the attractor.
# The settings under which the hybrid motion passes it (all motions use them, so that they compare):
# kernels of weight 4 and value 0.85 at each disc radius (sigma ≈ 1.24 r: each kernel is steepest
# outside its disc, so a motion that climbs the ridge head-on lingers in front of the obstacle, not
# inside it; the overlapping kernels make a ridge and a dome over the cavity high enough that the
# geodesic phase slides off instead of climbing over), an under-damped flat field (D = I: the motion
# keeps the speed the geodesic phase lives on) and a 60 s horizon (the slide off is slow).
obstacle:
  shape: semicircle
  center: [-0.6, 0.0]
  size: 0.2
  radius: 0.05
  points: 50
  span: 90.0
  facing: attractor
kernel:
  weight: 4.0
  epsilon: 0.85
flat:
  damping: 1.0
rollout:
  duration: 60.0
