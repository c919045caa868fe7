"""Point-cloud building blocks shared by the perception and success-prediction networks.

`PCNEncoder` is the PCN encoder of DESIGN.md (shared MLP 128 -> 256, max pool, concat, 512 -> 1024, max pool);
the SP networks reuse it. The modules here act on ONE cloud `(N, C)` (batch with `jax.vmap`); `SharedMLP` and
`PCNEncoder` also take leading batch axes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import nnx


class SharedMLP(nnx.Module):
    """Per-point MLP: Linear layers on the last axis, ReLU between (and after, unless `last_linear`)."""

    def __init__(
        self,
        widths: tuple[int, ...],
        *,
        rngs: nnx.Rngs,
        last_linear: bool = False,
        dtype: jnp.dtype | None = None,
        float32_first: bool = False,
    ):
        """dtype: compute dtype of the matrix products (None: the parameters' float32); bfloat16 multiplies in
        bfloat16 and accumulates in float32 (the parameters stay float32), several times faster on CPUs with
        AMX or AVX512-BF16 and on GPU tensor cores. float32_first: the first layer multiplies in float32
        whatever dtype (ours, for a layer reading 3 or 4 coordinates: too few products to gain from bfloat16,
        and rounding the coordinates to 8 bits would move every point)."""
        accumulate = None if dtype is None else jnp.float32
        self.layers = nnx.List(
            [
                nnx.Linear(
                    a,
                    b,
                    dtype=None if float32_first and i == 0 else dtype,
                    preferred_element_type=None if float32_first and i == 0 else accumulate,
                    rngs=rngs,
                )
                for i, (a, b) in enumerate(zip(widths[:-1], widths[1:], strict=True))
            ]
        )
        self.last_linear = last_linear

    def __call__(self, x: jax.Array) -> jax.Array:
        """x: (..., widths[0]) -> (..., widths[-1])."""
        return self._after_first(_product(self.layers[0], x) + self.layers[0].bias[...])

    def joined(
        self, local: jax.Array, shared: jax.Array, pool: bool = False, mask: jax.Array | None = None
    ) -> jax.Array:
        """self(concatenate([local, shared broadcast to every row of local])) without forming the join:
        local (..., N, a), shared (..., b) with a + b = widths[0] -> (..., N, widths[-1]). The first layer's
        product with the shared part is computed once instead of per row (ours; equal up to float rounding).
        pool: the masked max over the N rows instead, (..., widths[-1]) (`masked_max`; mask (..., N))."""
        first = self.layers[0]
        kernel = first.kernel[...]
        width = local.shape[-1]
        once = _product(first, shared, kernel[width:]) + first.bias[...]
        return self._after_first(_product(first, local, kernel[:width]) + once[..., None, :], pool, mask)

    def _after_first(self, x: jax.Array, pool: bool = False, mask: jax.Array | None = None) -> jax.Array:
        """The rest of the MLP on the first layer's output x (before its activation); pool: max over the
        rows (axis -2) at the end, with a linear last layer's bias added after the max (ours: the same
        numbers, since rounding is monotonic, and one pass less over the largest activation)."""
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            if i > 0:
                x = _product(layer, x)
                if not (pool and i == last and self.last_linear):
                    x = x + layer.bias[...]
            if i < last or not self.last_linear:
                x = jax.nn.relu(x)
        if not pool:
            return x
        x = masked_max(x, mask)
        return x + self.layers[last].bias[...] if self.last_linear and last > 0 else x


def _product(layer: nnx.Linear, x: jax.Array, kernel: jax.Array | None = None) -> jax.Array:
    """x @ kernel (default: the layer's) as the layer computes it: in its compute dtype, accumulated in its
    preferred element type. The bias is left to the caller and stays float32."""
    kernel = layer.kernel[...] if kernel is None else kernel
    if layer.dtype is not None:
        x, kernel = x.astype(layer.dtype), kernel.astype(layer.dtype)
    extra = {}
    if layer.preferred_element_type is not None:
        extra["preferred_element_type"] = layer.preferred_element_type
    return jnp.matmul(x, kernel, precision=layer.precision, **extra)


class PCNEncoder(nnx.Module):
    """PCN encoder (Yuan et al. 2018, DESIGN.md "Completion"): a global feature of one cloud.

    points: (..., N, in_features) -> (..., feature_dim). Widths: first PointNet 128 -> 256, max pool, the
    pooled feature concatenated to every point, second PointNet 512 -> 1024, max pool (reference code).
    Leading axes batch clouds: every product is then one matrix product over all their points.
    """

    def __init__(
        self,
        in_features: int = 3,
        widths1: tuple[int, int] = (128, 256),
        widths2: tuple[int, int] = (512, 1024),
        *,
        rngs: nnx.Rngs,
        dtype: jnp.dtype | None = None,
    ):
        self.first = SharedMLP(
            (in_features, widths1[0], widths1[1]),
            rngs=rngs,
            last_linear=True,
            dtype=dtype,
            float32_first=True,
        )
        self.second = SharedMLP(
            (2 * widths1[1], widths2[0], widths2[1]), rngs=rngs, last_linear=True, dtype=dtype
        )
        self.feature_dim = widths2[1]

    def __call__(self, points: jax.Array, mask: jax.Array | None = None) -> jax.Array:
        """points: (..., N, in_features); mask: optional (..., N) bool of valid points -> (..., feature)."""
        local = self.first(points)
        pooled = masked_max(local, mask)
        # the pooled feature joins every point: its share of the second MLP's first layer is computed once
        # (SharedMLP.joined), about 16 % of the encoder's products at the reference widths
        return self.second.joined(local, pooled, pool=True, mask=mask)


def masked_max(x: jax.Array, mask: jax.Array | None) -> jax.Array:
    """Max over the point axis of x: (..., N, C) -> (..., C), ignoring rows where mask (..., N) is False."""
    if mask is None:
        return jnp.max(x, axis=-2)
    return jnp.max(jnp.where(mask[..., None], x, -jnp.inf), axis=-2)


def knn_indices(points: jax.Array, k: int) -> jax.Array:
    """Indices (N, k) of the k nearest points (the point itself included) of points: (N, D)."""
    sq = jnp.sum(points * points, axis=-1)
    dist2 = sq[:, None] + sq[None, :] - 2.0 * points @ points.T
    _, idx = jax.lax.top_k(-dist2, k)
    return idx


class EdgeConv(nnx.Module):
    """DGCNN edge convolution over a fixed neighbour graph: max_j h([x_i, x_j - x_i]).

    features: (N, C), neighbours: (N, k) int -> (N, out).
    """

    def __init__(self, in_features: int, widths: tuple[int, ...], *, rngs: nnx.Rngs):
        self.mlp = SharedMLP((2 * in_features, *widths), rngs=rngs)

    def __call__(self, features: jax.Array, neighbours: jax.Array) -> jax.Array:
        centre = features[:, None, :]
        edges = jnp.concatenate(
            [
                jnp.broadcast_to(centre, (*neighbours.shape, features.shape[-1])),
                features[neighbours] - centre,
            ],
            axis=-1,
        )
        return jnp.max(self.mlp(edges), axis=1)
