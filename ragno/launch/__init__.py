"""Launching: compose.yaml as a plan, the local launcher, a Zenoh router."""
