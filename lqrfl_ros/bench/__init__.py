"""
Benchmarks behind ``lqrfl bench``: each figure is measured beside its baseline in one run.

Benchmarks time things; tests never do. Ratios against a baseline measured in the same run
are what carries over between machines.
"""
