"""GQ cost (Eq. 7-8): the probability that both contact lines lie in their friction cones when each contact
angle is truncated-normal around its nominal value, g = F(theta_max; mu_l) F(theta_max; mu_r).

mu_j = arccos(b_j . n_j) at the grasp's extreme contacts (the reference code's contact pair), F the CDF of
the normal (mode mu, scale sigma) truncated to [0, pi].
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
from jax.scipy.special import ndtr

from gpp.geometry.antipodal import AntipodalResult


@dataclasses.dataclass(frozen=True)
class GQConfig:
    """GQ parameters."""

    sigma: float = 0.13  # rad, scale of the contact-angle distribution; reference code
    cone_half_angle_deg: float = 12.0  # theta_max; reference code


DEFAULT_GQ = GQConfig()


def truncated_normal_cdf(
    x: jnp.ndarray, mu: jnp.ndarray, sigma: float, low: float = 0.0, high: float = math.pi
):
    """CDF at x of N(mu, sigma^2) truncated to [low, high] (elementwise)."""
    a = ndtr((low - mu) / sigma)
    b = ndtr((high - mu) / sigma)
    value = (ndtr((jnp.clip(x, low, high) - mu) / sigma) - a) / jnp.maximum(b - a, 1e-30)
    return jnp.clip(value, 0.0, 1.0)


def gq_probability(result: AntipodalResult, config: GQConfig = DEFAULT_GQ) -> jnp.ndarray:
    """g of Eq. 8 from antipodal-test results (any leading shape); 0 where the hand holds no contact pair."""
    theta_max = math.radians(config.cone_half_angle_deg)
    mu_l = jnp.arccos(jnp.clip(result.cos_left, -1.0, 1.0))
    mu_r = jnp.arccos(jnp.clip(result.cos_right, -1.0, 1.0))
    g = truncated_normal_cdf(theta_max, mu_l, config.sigma) * truncated_normal_cdf(
        theta_max, mu_r, config.sigma
    )
    return jnp.where(result.has_contacts & (result.cos_left > -1.0), g, 0.0)
