"""Recording: MCAP files written, read, recovered and replayed."""
