"""CU cost (Eq. 9-10): products of per-contact P(segmented correctly) x P(completion within beta).

Grasps: the two extreme contacts l, r of the antipodal test. Places: the three vertices of the hull
triangle the object rests on (the support facet under the centroid).
"""

from __future__ import annotations

import jax.numpy as jnp

from gpp.costs.inputs import Uncertainties
from gpp.geometry.antipodal import AntipodalResult


def point_probability(uncertainties: Uncertainties) -> jnp.ndarray:
    """(N,) P(V_i) P(Vbar_i | V_i) of every completed point."""
    return uncertainties.segmentation * uncertainties.completion


def cu_grasp_probability(result: AntipodalResult, uncertainties: Uncertainties) -> jnp.ndarray:
    """Eq. 9 for grasps with antipodal-test results (leading axis G) -> (G,); 0 without contacts."""
    q = point_probability(uncertainties)
    g = q[result.left] * q[result.right]
    return jnp.where(result.has_contacts, g, 0.0)


def cu_place_probability(support_triangles: jnp.ndarray, uncertainties: Uncertainties) -> jnp.ndarray:
    """Eq. 10 for (P, 3) contact triangles (cloud indices) -> (P,)."""
    q = point_probability(uncertainties)
    return jnp.prod(q[support_triangles], axis=-1)
