# A convex ball (one disc) of radius 0.1 between the starts and the attractor.
shape: ball
center: [-0.5, 0.0]
radius: 0.1
