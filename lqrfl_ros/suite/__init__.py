"""The bootstrap behind ``lqrfl run``: params files, node processes, the suite run."""
