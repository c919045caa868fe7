"""gpp.geometry."""
