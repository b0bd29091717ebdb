"""The Mamdani fuzzy supervisor: membership functions, rule base, exact fast inference."""
