"""Shared test fixtures. Importing gpp first sets the XLA flags before jax initialises."""

import gpp  # noqa: F401
