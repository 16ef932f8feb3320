"""Runs as data: specs, execution in workers, the run store, batches."""
