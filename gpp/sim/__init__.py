"""gpp.sim."""
