"""Offline analysis: the Table 4 reproduction, batch experiments, their reports and plots."""
