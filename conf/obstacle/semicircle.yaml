# 50 discs of radius 0.05 on a ±90° arc of radius 0.2; the cavity opens away from the attractor.
shape: semicircle
center: [-0.6, 0.0]
size: 0.2
radius: 0.05
points: 50
span: 90.0
facing: attractor
