"""Measures computed from recorded arrays (pure numpy, no FMI)."""
