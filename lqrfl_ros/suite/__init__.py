"""The bootstrap behind ``lqrfl run``: params files, node processes, the probe, the suite run."""
