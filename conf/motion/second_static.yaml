# @package _global_
# Second order with the static deformation (stagnates right after a convex obstacle: the paper's figure).
motion: second_static
