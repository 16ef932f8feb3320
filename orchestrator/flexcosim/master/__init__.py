"""The master: one co-simulation run (instances, wiring, exchange, stepping, recording)."""
