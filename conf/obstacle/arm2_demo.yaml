# A ball on the middle of the first test demonstration of a trained field (joint space, rad).
shape: ball
radius: 0.15
on_demo: [0, 0.5]
