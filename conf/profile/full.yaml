# @package _global_
# The full profile: the experiments as configured in conf/reproduce.yaml (paper budgets).
profile: full
