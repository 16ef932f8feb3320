"""Building the FMUs (pythonfmu and native C) and the .ssp archives."""
