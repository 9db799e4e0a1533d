"""Experiments: running a scenario on the stack, its metrics, the demo."""
