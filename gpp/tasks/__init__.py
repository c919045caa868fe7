"""gpp.tasks."""
