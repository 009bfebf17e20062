# @package _global_
# The recipe defaults, tuned for wall time on a 2-core CPU (benchmarks/time_to_solve.py), are
# the schema's own defaults (torchrl_pc/training/config.py): this preset overrides nothing.
{}
