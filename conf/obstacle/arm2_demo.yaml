# @package _global_
# A ball of radius 0.1 rad at half the arc length of the first test demonstration of a trained
# two-link-arm field (field=<train run>; joint space, rad), from the test starts (starts.count=32: and
# seeded copies jittered by N(0, 0.03²)). The learned field is slower than the flat one (its
# demonstrations last 20 s) and the detour slows it further: a 90 s horizon, a 0.05 rad tolerance and
# a 0.002 rad/s stagnation speed. Kernel weight 3: where the learned slope opposes the kernel's,
# psi + eta k is flat and the obstacle invisible, so too low a weight lets a trained field into the
# ball, and too high a one stalls the flow in front of it.
obstacle:
  shape: ball
  radius: 0.1
  on_demo: [0, 0.5]
kernel:
  weight: 3.0
starts:
  kind: demos
  count: 0
  jitter: 0.03
rollout:
  duration: 90.0
metrics:
  tolerance: 0.05
  stagnation_speed: 0.002
