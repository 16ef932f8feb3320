"""The system model (components, connections, parameters) and SSP 1.0 archives."""
