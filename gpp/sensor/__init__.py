"""gpp.sensor."""
