"""Listeners of a running suite: the probe that rebuilds a run, the MCAP recorder, the monitor."""
