"""gpp.robot."""
