"""gpp.evaluation."""
