"""Closed-loop simulation, named scenarios and the metrics of a run."""
