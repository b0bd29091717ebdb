"""Controllers: LQR design and tracking law, baselines, their registry, safety, stability."""
