"""gpp.planning."""
