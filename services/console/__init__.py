"""The operator's web console service (ragno console)."""
