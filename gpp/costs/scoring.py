"""The batched scorer the regrasp planner calls: all G grasps and all P places of one object, one preset,
one jitted call (MC: the shape samples and the G x M antipodal and P x M stability tests included).

    scores = score_grasps_and_places("mc", cloud, uncertainties, world_from_hand, placed_from_cloud,
                                     support_triangles, key=jax.random.key(0))
    scores.grasp_costs  # (G,) per-occurrence cost: 0.5 * w2 * -log g (added at both steps using the grasp)
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gpp.costs.cu import cu_grasp_probability, cu_place_probability
from gpp.costs.gq import DEFAULT_GQ, GQConfig, gq_probability
from gpp.costs.inputs import ObjectCloud, Uncertainties
from gpp.costs.mc import (
    DEFAULT_MC,
    MCConfig,
    SampleColumns,
    ShapeSamples,
    laplace_probability,
    mc_grasp_counts,
    mc_place_counts,
    sample_shapes,
)
from gpp.costs.presets import CostPreset, get_preset
from gpp.costs.sp import SPModels, sp_grasp_probability, sp_place_probability
from gpp.errors import GppError
from gpp.geometry.antipodal import DEFAULT_ANTIPODAL, AntipodalConfig, antipodal_batch


@dataclasses.dataclass(frozen=True)
class CostConfig:
    """Parameters of every estimator."""

    antipodal: AntipodalConfig = DEFAULT_ANTIPODAL
    gq: GQConfig = DEFAULT_GQ
    mc: MCConfig = DEFAULT_MC
    probability_floor: float = 1e-6  # probabilities are clipped to >= this before the log


DEFAULT_COSTS = CostConfig()


class Scores(NamedTuple):
    """grasp_costs (G,), place_costs (P,): per-occurrence costs (each enters a plan twice, see presets);
    grasp_probs (G,), place_probs (P,): the estimated g_i, p_i (products over the preset's estimators;
    1 where the preset has no such term)."""

    grasp_costs: jnp.ndarray
    place_costs: jnp.ndarray
    grasp_probs: jnp.ndarray
    place_probs: jnp.ndarray


def _grasp_probs(
    estimator, cloud, uncertainties, poses, samples, columns, sp: SPModels | None, config: CostConfig
):
    if estimator in ("gq", "cu"):
        result = antipodal_batch(cloud.points, cloud.normals, cloud.mask, poses, config.antipodal)
        if estimator == "gq":
            return gq_probability(result, config.gq)
        return cu_grasp_probability(result, uncertainties)
    if estimator == "mc":
        counts = mc_grasp_counts(cloud, samples, poses, config.antipodal, config.mc, columns=columns)
        return laplace_probability(counts, samples.points.shape[0])
    return sp_grasp_probability(sp, cloud, poses, uncertainties.completion)


def _place_probs(estimator, cloud, uncertainties, places, triangles, samples, sp: SPModels | None, config):
    if estimator == "cu":
        return cu_place_probability(triangles, uncertainties)
    if estimator == "mc":
        counts = mc_place_counts(samples, places, config.mc, cloud)
        return laplace_probability(counts, samples.points.shape[0])
    return sp_place_probability(sp, cloud, places, uncertainties.completion)


def _terms(probs: list[jnp.ndarray], factor: float, floor: float, size: int):
    if not probs:
        return jnp.zeros(size, jnp.float32), jnp.ones(size, jnp.float32)
    clipped = [jnp.clip(p, floor, 1.0) for p in probs]
    cost = sum(-0.5 * factor * jnp.log(p) for p in clipped)
    return cost, functools.reduce(jnp.multiply, clipped)


@functools.partial(jax.jit, static_argnames=("preset", "config", "sp_spec"))
def _score(
    preset,
    config,
    cloud,
    uncertainties,
    poses,
    places,
    triangles,
    key,
    samples,
    columns,
    sp_spec,
    sp_params,
):
    if preset.needs_samples and samples is None:
        samples = sample_shapes(key, cloud, uncertainties, config.mc)
    # the predictors as the caller gave them: the static part (functions and flags) with the traced params
    sp = None
    if sp_spec is not None:
        sp = dataclasses.replace(sp_spec, grasp_params=sp_params[0], place_params=sp_params[1])
    # On the CPU each estimator reads its inputs through an optimization barrier (ours): without it XLA fuses
    # a preset's estimators into one another (mc's and gq's grasp kernels both transform every point into
    # each hand's frame), and mc+gq's call took 1.2-1.3x the time of its estimators apart; the same numbers.
    # Accelerators keep XLA's own fusion (not measured there).
    apart = jax.lax.optimization_barrier if jax.default_backend() == "cpu" else lambda inputs: inputs
    inputs = (cloud, uncertainties, poses, places, triangles, samples, columns)
    grasp_probs, place_probs = [], []
    for estimator in preset.grasp:
        inputs = apart(inputs)
        cloud, uncertainties, poses, _, _, samples, columns = inputs
        grasp_probs.append(_grasp_probs(estimator, cloud, uncertainties, poses, samples, columns, sp, config))
    for estimator in preset.place if places.shape[0] > 0 else ():
        inputs = apart(inputs)
        cloud, uncertainties, _, places, triangles, samples, _ = inputs
        probs = _place_probs(estimator, cloud, uncertainties, places, triangles, samples, sp, config)
        place_probs.append(probs)
    grasp_costs, g = _terms(grasp_probs, preset.grasp_factor, config.probability_floor, poses.shape[0])
    place_costs, p = _terms(place_probs, preset.place_factor, config.probability_floor, places.shape[0])
    return Scores(grasp_costs, place_costs, g, p)


def _as_input(values: Any, dtype: Any) -> Any:
    """A jax array as it is (on its device); anything else converted by NumPy on the host, so that no eager
    device operation runs per call (the jitted call transfers it; on an accelerator each eager conversion is
    a dispatch of its own)."""
    return jnp.asarray(values, dtype) if isinstance(values, jax.Array) else np.asarray(values, dtype)


def uncommitted_key(key: jax.Array) -> jax.Array:
    """A PRNG key as a jitted computation may take beside its other inputs: a key committed to a device
    (`gpp.planning.regrasp.host_key` commits the planner's to the CPU) is rebuilt, same bits, from its data
    uncommitted, since a committed CPU key would pull an accelerator computation onto the CPU (or clash
    with inputs on other devices); an uncommitted key is returned as it is."""
    if isinstance(key, jax.Array) and getattr(key, "committed", False):
        data = np.asarray(jax.random.key_data(key))
        return jax.random.wrap_key_data(data, impl=jax.random.key_impl(key))
    return key


def score_grasps_and_places(
    preset: str | CostPreset,
    cloud: ObjectCloud,
    uncertainties: Uncertainties,
    world_from_hand: np.ndarray | jnp.ndarray,
    placed_from_cloud: np.ndarray | jnp.ndarray,
    support_triangles: np.ndarray | jnp.ndarray | None = None,
    *,
    key: jax.Array | int | None = None,
    config: CostConfig = DEFAULT_COSTS,
    samples: ShapeSamples | None = None,
    sample_columns: SampleColumns | None = None,
    sp: SPModels | None = None,
) -> Scores:
    """Score every grasp and temporary place of one object under one cost preset (one jitted call).

    preset: name in `gpp.costs.presets.PRESETS` or a CostPreset; unknown names raise GppError.
    cloud, uncertainties: the object's completed cloud (world frame) and per-point probabilities, padded
        (`gpp.costs.inputs.make_object_cloud`).
    world_from_hand: (G, 4, 4) hand poses in the cloud's frame.
    placed_from_cloud: (P, 4, 4) temporary placements (`gpp.geometry.placements.Placements`).
    support_triangles: (P, 3) int contact triangles of the placements (needed by "cu").
    key: PRNG key or int seed for the MC shape samples (needed by "mc", "mc+gq" unless `samples` given).
    samples: precomputed shape samples (reuse across planner iterations: same samples, comparable costs).
    sample_columns: `gpp.costs.mc.sample_columns(samples)`, computed once with the samples (the same costs;
        the MC grasp counts 1.5x faster on the CPU).
    sp: the SP predictors (needed by "sp").
    Shapes are static: keep G, P and the padded N fixed across calls to compile once.
    """
    preset = get_preset(preset)
    poses = _as_input(world_from_hand, np.float32).reshape(-1, 4, 4)
    places = _as_input(placed_from_cloud, np.float32).reshape(-1, 4, 4)
    if "cu" in preset.place and places.shape[0] > 0:
        if support_triangles is None:
            raise GppError(
                "the 'cu' cost needs the placements' support_triangles (Placements.support_triangles)"
            )
        if np.any(np.asarray(support_triangles) < 0):
            raise GppError("the 'cu' cost needs a contact triangle for every placement (found -1 entries)")
    triangles = (
        np.zeros((places.shape[0], 3), np.int32)
        if support_triangles is None
        else _as_input(support_triangles, np.int32)
    )
    if preset.needs_samples and samples is None:
        if key is None:
            raise GppError(
                f"the {preset.name!r} cost samples shapes: pass key= (a jax PRNG key or an int seed)"
            )
        key = uncommitted_key(jax.random.key(key) if isinstance(key, int) else key)
    else:
        key = None  # not used: no shape samples are drawn
    sp_spec, sp_params = None, (None, None)
    if preset.needs_sp:
        if sp is None:
            raise GppError("the 'sp' cost needs the success predictors: pass sp=SPModels(...)")
        # static: the predictors and every flag of SPModels (row buckets, certainty columns); traced: params
        sp_spec = dataclasses.replace(sp, grasp_params=None, place_params=None)
        sp_params = (sp.grasp_params, sp.place_params)
    return _score(
        preset,
        config,
        cloud,
        uncertainties,
        poses,
        places,
        triangles,
        key,
        samples,
        sample_columns if samples is not None else None,
        sp_spec,
        sp_params,
    )
