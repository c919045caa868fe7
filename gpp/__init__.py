"""gpp: pick-and-place of partially visible, novel objects under perceptual uncertainty.

Importing the package configures JAX for this project before jax initialises (see `_env`).
"""

from gpp import _env

_env.configure()

__version__ = "0.1.0"
