"""The node runtime: Zenoh sessions, typed endpoints, validated codec, wire bytes."""
