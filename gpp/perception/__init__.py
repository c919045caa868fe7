"""gpp.perception."""
