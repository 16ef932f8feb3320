"""The flexcosim command line."""
