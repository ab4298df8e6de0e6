"""Benchmarks: `python -m bench NAME` from the repository root. Each reports ratios against a
baseline measured in the same run, alternating the two in rounds (the machines are shared)."""
