# @package _global_
# First-order motion: the gradient flow on the deformed manifold (avoids convex obstacles, reaches x*;
# stagnates in front of a concave one).
motion: first
