"""PRISM benchmarks: speed, accuracy against cost, scaling (``python -m benchmarks --help``)."""
