"""gpp.costs."""
