# bench: benchmarks (not tests): print measured figures.
