"""Listeners of a running suite: the MCAP recorder, the monitor, the Foxglove bridge."""
