"""Success-prediction (SP) networks of the paper (Section V-B-4): P(grasp antipodal), P(place stable).

Both are a PCN encoder -> FC 1024 -> FC 1024 -> one logit -> sigmoid(logit / T), trained with BCE on labels
of the ground-truth judges (gpp.perception.success_data). Inputs: a grasp is the completed cloud's points in
the hand's closing region, hand frame, resampled to 128; a place is the completed cloud at the placement
with its bottom centre at the origin. Inference is a pure function of the split state, vmapped over a batch.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx, serialization, struct

from gpp.errors import GppError, unknown_name
from gpp.geometry.antipodal import closing_region_input
from gpp.geometry.gripper import DEFAULT_GRIPPER, GripperConfig
from gpp.machine import cpu_flags
from gpp.perception.checkpoint import (
    WEIGHTS_DIR,
    _config_from_json,
    _config_to_json,
    check_params_match,
)
from gpp.perception.pointnet import PCNEncoder, SharedMLP

KINDS = ("grasp", "place")
WEIGHT_DIRS = {"grasp": "sp_grasp", "place": "sp_place"}  # assets/weights/<dir>/<task or default>/
GRASP_POINTS = 128  # DESIGN.md "SP networks"
PLACE_POINTS = 1024  # DESIGN.md "SP networks"
# A grasp whose closing region holds fewer distinct completed points than this gets probability 0: the
# network would be guessing from a handful of points, and the antipodal test needs contacts on both sides.
MIN_GRASP_POINTS = 8
FORMAT_VERSION = 1
COMPUTE_DTYPES = ("float32", "bfloat16")
# What the planner's sp cost may be asked for: a compute dtype, or "auto" (`resolve_compute_dtype`)
SP_DTYPE_CHOICES = ("auto", *COMPUTE_DTYPES)
# /proc/cpuinfo flags of x86 CPUs that multiply bfloat16 in hardware (AMX tiles, AVX512-BF16 dot products)
BF16_CPU_FLAGS = ("amx_bf16", "avx512_bf16")
# What a network predicts (ours; the SP dataset's label it was trained on). "judge": the ground-truth judge of
# its kind, the dataset's <kind>_label (grasp: the simulator's grasp judge,
# `gpp.geometry.judges.judge_grasps`: exactly one true object in the closing region, no hand contact,
# antipodal on the true cloud; place: the physics judge), which the SP issue asks for. "antipodal" (grasp
# networks): the antipodal part of that judge alone, the dataset's grasp_antipodal: the paper's event G_i of
# Eq. 6 ("the i-th grasp is antipodal"), with collisions left to the planner's feasibility test.
LABELS = {"grasp": ("judge", "antipodal"), "place": ("judge",)}


@dataclasses.dataclass(frozen=True)
class SuccessConfig:
    """Architecture and calibration of one SP network (stored in config.json)."""

    kind: str = "grasp"  # "grasp" or "place"
    num_points: int = GRASP_POINTS  # 128 grasp, 1024 place (DESIGN.md)
    encoder_widths1: tuple[int, int] = (128, 256)  # PCN encoder, reference code
    encoder_widths2: tuple[int, int] = (512, 1024)  # reference code
    head_widths: tuple[int, ...] = (1024, 1024)  # FC 1024 -> 1024 -> logit (DESIGN.md)
    input_unit: float = 0.05  # m per network input unit: hand-frame coordinates are within +-0.0425 m
    min_points: int = 0  # fewer distinct input points -> probability 0 (grasp: MIN_GRASP_POINTS)
    temperature: float = 1.0  # P = sigmoid(logit / T), fitted on held-out data (calibration)
    # Inference setting, ours: "bfloat16" multiplies in bfloat16 with float32 accumulation (the stored
    # parameters stay float32); `with_compute_dtype` switches a loaded network.
    compute_dtype: str = "float32"
    label: str = "judge"  # what it predicts: LABELS (label_key names the dataset field)
    # Ours (the paper's networks read the points alone): each input row also carries the completion
    # certainty of its point (Ubar, 1 for a sensed point; the SP data's <kind>_certainty), as a 4th column.
    # In the hand frame (grasps) or at a placement the network cannot tell the sensed side of the object from
    # the completed one; this column tells it.
    certainty_input: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise unknown_name("SP network kind", self.kind, KINDS)
        if self.label not in LABELS[self.kind]:
            raise unknown_name(f"SP {self.kind} label", self.label, LABELS[self.kind])
        if self.compute_dtype not in COMPUTE_DTYPES:
            raise unknown_name("SP compute dtype", self.compute_dtype, COMPUTE_DTYPES)
        if self.num_points < 1 or self.temperature <= 0 or self.input_unit <= 0:
            raise GppError("num_points must be >= 1, temperature and input_unit > 0")

    @classmethod
    def for_kind(cls, kind: str, **overrides: Any) -> SuccessConfig:
        """The DESIGN.md configuration of a kind ("grasp": 128 hand-frame points; "place": 1024 points)."""
        if kind not in KINDS:
            raise unknown_name("SP network kind", kind, KINDS)
        defaults: dict[str, Any] = (
            {"num_points": GRASP_POINTS, "input_unit": 0.05, "min_points": MIN_GRASP_POINTS}
            if kind == "grasp"
            else {"num_points": PLACE_POINTS, "input_unit": 0.1, "min_points": 0}
        )
        return cls(kind=kind, **{**defaults, **overrides})


def check_kinds(kinds: tuple[str, ...] | list[str]) -> None:
    """GppError naming KINDS for any name in kinds that is not an SP network kind."""
    for kind in kinds:
        if kind not in KINDS:
            raise unknown_name("SP network", kind, KINDS)


def network_inputs(dataset: dict[str, np.ndarray], config: SuccessConfig) -> np.ndarray:
    """The inputs (S, N, input_features) of a network of config from an SP dataset dict
    (`gpp.perception.success_data`): <kind>_inputs, with <kind>_certainty as a 4th column when
    config.certainty_input. GppError when the dataset has no certainty (made before it was stored)."""
    inputs = np.asarray(dataset[f"{config.kind}_inputs"], np.float32)
    if not config.certainty_input:
        return inputs
    key = f"{config.kind}_certainty"
    if key not in dataset:
        raise GppError(
            f"this SP dataset has no {key} (generated before it was stored): a network with "
            "certainty_input needs data generated again (gpp.perception.success_data)"
        )
    return np.concatenate([inputs, np.asarray(dataset[key], np.float32)[..., None]], axis=-1)


def label_key(config: SuccessConfig) -> str:
    """The SP dataset field (`gpp.perception.success_data`) holding what a network of config predicts."""
    return "grasp_antipodal" if config.label == "antipodal" else f"{config.kind}_label"


def input_features(config: SuccessConfig) -> int:
    """Columns of a network's input rows: x, y, z [m], and the point's completion certainty when
    config.certainty_input."""
    return 4 if config.certainty_input else 3


class SuccessNet(nnx.Module):
    """One cloud (N, input_features) in the network frame [m] (x, y, z, optionally Ubar) -> one logit ()."""

    def __init__(self, config: SuccessConfig, *, rngs: nnx.Rngs):
        features = input_features(config)
        # m per network unit on x, y, z; the certainty column is a probability already (a static tuple,
        # not part of the state)
        self.units = (config.input_unit,) * 3 + (1.0,) * (features - 3)
        dtype = None if config.compute_dtype == "float32" else jnp.dtype(config.compute_dtype)
        self.encoder = PCNEncoder(
            features, config.encoder_widths1, config.encoder_widths2, rngs=rngs, dtype=dtype
        )
        self.head = SharedMLP(
            (config.encoder_widths2[-1], *config.head_widths, 1), rngs=rngs, last_linear=True, dtype=dtype
        )

    def __call__(self, points: jax.Array) -> jax.Array:
        """points (..., N, input_features) -> (...) logits: leading axes batch the clouds (one matrix
        product per layer over all their points, not a vmap of per-cloud products)."""
        return self.head(self.encoder(points / jnp.asarray(self.units, points.dtype)))[..., 0]


@struct.dataclass
class SuccessParams:
    """A split SP network: array state (pytree) plus its static graph and config."""

    state: nnx.State
    graphdef: nnx.GraphDef = struct.field(pytree_node=False)
    config: SuccessConfig = struct.field(pytree_node=False)


def init_success(config: SuccessConfig, seed: int = 0) -> SuccessParams:
    """Fresh network parameters for config."""
    graphdef, state = nnx.split(SuccessNet(config, rngs=nnx.Rngs(seed)))
    return SuccessParams(state=state, graphdef=graphdef, config=config)


def with_compute_dtype(params: SuccessParams, compute_dtype: str) -> SuccessParams:
    """The same network (same float32 parameters) computing its matrix products in compute_dtype
    ("float32" or "bfloat16", float32 accumulation)."""
    config = dataclasses.replace(params.config, compute_dtype=compute_dtype)
    graphdef, _ = nnx.split(nnx.eval_shape(lambda: SuccessNet(config, rngs=nnx.Rngs(0))))
    return SuccessParams(state=params.state, graphdef=graphdef, config=config)


def cpu_has_bf16_units(cpuinfo: str | Path = "/proc/cpuinfo") -> bool:
    """Whether this CPU multiplies bfloat16 in hardware (a flag of BF16_CPU_FLAGS in cpuinfo's first
    "flags" line; False where the file is missing, e.g. not Linux)."""
    return not cpu_flags(cpuinfo).isdisjoint(BF16_CPU_FLAGS)


def resolve_compute_dtype(
    name: str, backend: str | None = None, cpuinfo: str | Path = "/proc/cpuinfo"
) -> str:
    """A name of SP_DTYPE_CHOICES as the compute dtype it stands for on this machine.

    "auto" (ours, the planner's default): the reduced-precision matrix units the hardware has, as
    accelerators use them by default. On a GPU that is "float32", whose products XLA's default precision
    already computes in TF32 (10-bit mantissas) on Ampere and later; on a CPU with bfloat16 units
    (`cpu_has_bf16_units`) "bfloat16" (8-bit mantissas, float32 accumulation; on the 2-core AMX CPU the
    shipped grasp network runs about 3x faster); "float32" elsewhere, where bfloat16 would be emulated.
    Probabilities move by about 1e-3 (docs/planning.md). backend: default `jax.default_backend()`;
    cpuinfo: where the CPU's flags are read.
    """
    if name not in SP_DTYPE_CHOICES:
        raise unknown_name("SP compute dtype", name, SP_DTYPE_CHOICES)
    if name != "auto":
        return name
    backend = jax.default_backend() if backend is None else backend
    return "bfloat16" if backend == "cpu" and cpu_has_bf16_units(cpuinfo) else "float32"


# ------------------------------------------------------------------------------------------- encodings


def grasp_encoding(
    points: jax.Array,
    mask: jax.Array,
    world_from_hand: jax.Array,
    gripper: GripperConfig = DEFAULT_GRIPPER,
    num_points: int = GRASP_POINTS,
) -> tuple[jax.Array, jax.Array]:
    """Input of the grasp network for one grasp: (num_points, 3) hand-frame points [m] and their count.

    points: (N, 3) completed cloud, world frame [m]; mask: (N,) bool valid rows; world_from_hand: (4, 4).
    The rows are `gpp.geometry.antipodal.closing_region_rows`: all inside points when count <= num_points
    (repeated cyclically, which a max-pool encoder ignores), an even subset otherwise; the planner's SP cost
    reads the same rows. Zeros when the closing region is empty. count: () int32 number of inside points.
    """
    return closing_region_input(world_from_hand, points, mask, gripper.closing_half_extents, num_points)[:2]


def place_encoding(points: jax.Array, mask: jax.Array, placed_from_cloud: jax.Array) -> jax.Array:
    """Input of the place network: (N, 3) cloud at the placement, bottom centre at the origin [m].

    points: (N, 3) completed cloud [m] (any frame placed_from_cloud maps from); mask: (N,) bool. The bottom
    centre is (x, y of the bounding-box centre, lowest z) of the placed valid points; padding rows repeat
    the first valid point (max pooling ignores them). Same convention as gpp.costs.sp.place_input.
    """
    placed = points @ placed_from_cloud[:3, :3].T + placed_from_cloud[:3, 3]
    big = 1e3
    lo = jnp.min(jnp.where(mask[:, None], placed, big), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], placed, -big), axis=0)
    origin = jnp.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2]])
    first = placed[jnp.argmax(mask)]
    return jnp.where(mask[:, None], placed, first) - origin


def distinct_rows(points: jax.Array) -> jax.Array:
    """Number () int32 of distinct rows of (N, 3): the support size of a resampled grasp input (inputs
    repeat points, so the count survives the encoding and the predictor can apply MIN_GRASP_POINTS)."""
    same = jnp.all(points[:, None, :] == points[None, :, :], axis=-1)
    earlier = jnp.tril(same, k=-1)
    return jnp.sum(~jnp.any(earlier, axis=1)).astype(jnp.int32)


# ------------------------------------------------------------------------------------------- inference


def success_logit(params: SuccessParams, points: jax.Array) -> jax.Array:
    """Raw logit () of one input (N, 3) in the network frame [m] (before temperature and gating); with
    leading batch axes (..., N, 3), the logits (...) of each (the network batches them itself)."""
    return nnx.merge(params.graphdef, params.state)(points)


def success_probability(params: SuccessParams, points: jax.Array) -> jax.Array:
    """Calibrated P(success) () of one input (N, 3): sigmoid(logit / T), 0 when it has fewer than
    config.min_points distinct points."""
    return predict(params, points[None])[0]


def predict(params: SuccessParams, inputs: jax.Array) -> jax.Array:
    """Batched inference, the SP cost slot's predictor: (B, N, 3) inputs -> (B,) probabilities, each
    sigmoid(logit / T), 0 for an input with fewer than config.min_points distinct points."""
    p = jax.nn.sigmoid(predict_logits(params, inputs) / params.config.temperature)
    if params.config.min_points > 0:
        p = jnp.where(jax.vmap(distinct_rows)(inputs) >= params.config.min_points, p, 0.0)
    return p


def predict_logits(params: SuccessParams, inputs: jax.Array) -> jax.Array:
    """(B, N, 3) -> (B,) raw logits (calibration and evaluation)."""
    return success_logit(params, inputs)


_predict_jit = jax.jit(predict)
_logits_jit = jax.jit(predict_logits)


def batched(fn: Callable, params: SuccessParams, inputs: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """Host: apply a jitted (params, (B, N, 3)) -> (B,) in fixed-size chunks (one compilation)."""
    inputs = np.asarray(inputs, np.float32)
    out = []
    for start in range(0, len(inputs), batch_size):
        chunk = inputs[start : start + batch_size]
        pad = batch_size - len(chunk)
        if pad:
            chunk = np.concatenate([chunk, np.repeat(chunk[:1], pad, axis=0)])
        out.append(np.asarray(fn(params, jnp.asarray(chunk)))[: batch_size - pad])
    return np.concatenate(out) if out else np.zeros(0, np.float32)


# ------------------------------------------------------------------------------------------ checkpoints


def save_success(path: str | Path, params: SuccessParams, metadata: dict | None = None) -> Path:
    """Write directory path: params.msgpack (flax msgpack of float32 arrays) and config.json."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    pure = jax.tree.map(lambda x: np.asarray(x, np.float32), nnx.to_pure_dict(params.state))
    (path / "params.msgpack").write_bytes(serialization.msgpack_serialize(pure))
    document = {
        "format_version": FORMAT_VERSION,
        "kind": WEIGHT_DIRS[params.config.kind],
        "config": _config_to_json(params.config),
        "metadata": metadata or {},
    }
    (path / "config.json").write_text(json.dumps(document, indent=2) + "\n")
    return path


def read_success_config(path: str | Path) -> tuple[SuccessConfig, dict]:
    """(config, metadata) of an SP checkpoint directory; GppError naming the file when missing/malformed."""
    config_file = Path(path) / "config.json"
    if not config_file.is_file():
        raise GppError(f"SP network config not found: {config_file}")
    try:
        document = json.loads(config_file.read_text())
        if document["kind"] not in WEIGHT_DIRS.values():
            raise KeyError(f"kind {document['kind']!r}")
        config = _config_from_json(SuccessConfig, document["config"], config_file)
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise GppError(
            f"malformed SP network config {config_file}: {error!r}; expected format_version, kind "
            f"({', '.join(WEIGHT_DIRS.values())}), config, metadata"
        ) from error
    return config, document.get("metadata", {})


def load_success(path: str | Path, expected_kind: str | None = None) -> SuccessParams:
    """Params of an SP checkpoint directory; every array must match the config's shapes (errors name the
    file). expected_kind: "grasp" or "place"."""
    path = Path(path)
    config, _ = read_success_config(path)
    if expected_kind is not None and config.kind != expected_kind:
        raise GppError(f"{path / 'config.json'} holds a {config.kind} SP network, expected {expected_kind}")
    params_file = path / "params.msgpack"
    if not params_file.is_file():
        raise GppError(f"SP network params not found: {params_file}")
    try:
        restored = serialization.msgpack_restore(params_file.read_bytes())
    except Exception as error:  # msgpack raises several unrelated types on corrupt data
        raise GppError(f"cannot read SP network params {params_file}: {error!r}") from error
    params = jax.eval_shape(lambda: init_success(config))
    check_params_match(nnx.to_pure_dict(params.state), restored, params_file, path / "config.json")
    state = params.state
    nnx.replace_by_pure_dict(state, jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), restored))
    return params.replace(state=state)


# Shipped SP weight sets: "default" (the reference widths of DESIGN.md, per task where one is shipped),
# "narrow" (ours: gpp.perception.success_recipes.NARROW_WIDTHS, 16x fewer multiply-adds per grasp point, the
# fast choice for the sp cost on a CPU; trained on the DGCNN segmenter's perception, twelfth session) and
# "narrow_hm" (the narrow recipe trained on the 2-core CPU on the shipped height-map segmenter's perception,
# twenty-second session: the first set whose place network beats the paper's precision at 0.95 on test1,
# docs/success_prediction.md) and "narrow_free" (the narrow recipe trained from a random start on the 2-core
# CPU on the SP data of the shipped perception, thirty-fourth session: the grasp network on the grasps the
# planner's hand test lets through, `--grasp-samples obstacle_free`; the first set whose place network beats
# every paper number). A set is assets/weights/sp_<kind>/<name>/.
SP_WEIGHT_SETS = ("default", "narrow", "narrow_hm", "narrow_free")


def default_sp_weights(kind: str, task: str = "packing", weights: str = "default") -> Path:
    """Shipped weights of an SP kind. weights "default": assets/weights/sp_<kind>/<task>, else
    .../sp_<kind>/default; another of SP_WEIGHT_SETS: .../sp_<kind>/<weights>."""
    if kind not in KINDS:
        raise unknown_name("SP network kind", kind, KINDS)
    if weights not in SP_WEIGHT_SETS:
        raise unknown_name("SP weight set", weights, SP_WEIGHT_SETS)
    if weights != "default":
        return WEIGHTS_DIR / WEIGHT_DIRS[kind] / weights
    task_dir = WEIGHTS_DIR / WEIGHT_DIRS[kind] / task
    return task_dir if (task_dir / "config.json").is_file() else WEIGHTS_DIR / WEIGHT_DIRS[kind] / "default"


def sp_weight_paths(task: str = "packing", weights: str = "default") -> dict[str, Path]:
    """Checkpoint folder of each SP network ("grasp", "place") for `weights`: a shipped set of SP_WEIGHT_SETS,
    or a folder of one's own laid out as `train/sp_train.py --out OUT` writes it (OUT/weights: sp_grasp/ and
    sp_place/, each with a <task> or default checkpoint). A network the folder does not hold is the shipped
    default set's (e.g. a folder with only a retrained grasp network). GppError when `weights` is neither."""
    if weights in SP_WEIGHT_SETS:
        return {kind: default_sp_weights(kind, task, weights) for kind in KINDS}
    folder = Path(weights)
    found = {}
    for kind in KINDS:
        for sub in (task, "default"):
            candidate = folder / WEIGHT_DIRS[kind] / sub
            if (candidate / "config.json").is_file():
                found[kind] = candidate
                break
    if not found:
        raise GppError(
            f"unknown SP weight set {weights!r}: valid SP weight sets: {', '.join(SP_WEIGHT_SETS)}, or a "
            f"folder holding {WEIGHT_DIRS['grasp']}/<{task}|default> or "
            f"{WEIGHT_DIRS['place']}/<{task}|default> checkpoints (train/sp_train.py's OUT/weights)"
        )
    return {kind: found.get(kind, default_sp_weights(kind, task)) for kind in KINDS}


def _load_predictor(
    kind: str, path: str | Path | None, task: str
) -> tuple[Callable[[jax.Array], jax.Array], SuccessParams]:
    params = load_success(path or default_sp_weights(kind, task), kind)
    return (lambda inputs: _predict_jit(params, jnp.asarray(inputs, jnp.float32))), params


def load_grasp_predictor(
    path: str | Path | None = None, task: str = "packing"
) -> tuple[Callable[[jax.Array], jax.Array], SuccessParams]:
    """(fn, params) from a checkpoint (default: the shipped grasp weights). fn: (G, 128, 3) hand-frame
    inputs (grasp_encoding) -> (G,) P(grasp succeeds); jitted."""
    return _load_predictor("grasp", path, task)


def load_place_predictor(
    path: str | Path | None = None, task: str = "packing"
) -> tuple[Callable[[jax.Array], jax.Array], SuccessParams]:
    """(fn, params) from a checkpoint (default: the shipped place weights). fn: (P, 1024, 3) placed
    inputs (place_encoding) -> (P,) P(place stable); jitted."""
    return _load_predictor("place", path, task)


def sp_models(
    task: str = "packing",
    grasp_path: str | Path | None = None,
    place_path: str | Path | None = None,
    compute_dtype: str = "float32",
    weights: str = "default",
):
    """The SP networks of `weights` (a shipped set of SP_WEIGHT_SETS or a folder: `sp_weight_paths`), or the
    given checkpoint directories, as the `sp` cost slot's gpp.costs.sp.SPModels (predict, params pairs),
    computing in compute_dtype (`with_compute_dtype`; "auto": `resolve_compute_dtype`)."""
    from gpp.costs.sp import SPModels

    compute_dtype = resolve_compute_dtype(compute_dtype)
    paths = sp_weight_paths(task, weights)
    grasp = load_success(grasp_path or paths["grasp"], "grasp")
    place = load_success(place_path or paths["place"], "place")
    if compute_dtype != "float32":
        grasp, place = with_compute_dtype(grasp, compute_dtype), with_compute_dtype(place, compute_dtype)
    return SPModels(
        grasp=predict,
        grasp_params=grasp,
        place=predict,
        place_params=place,
        grasp_ignores_repeats=True,
        grasp_certainty=grasp.config.certainty_input,
        place_certainty=place.config.certainty_input,
    )


def sp_predictors(task: str = "packing") -> tuple[Callable, SuccessParams, Callable, SuccessParams]:
    """(grasp predictor, grasp params, place predictor, place params) of the shipped weights; each
    predictor is `(params, inputs (B, N, 3)) -> (B,)` as gpp.costs.sp expects."""
    models = sp_models(task)
    return models.grasp, models.grasp_params, models.place, models.place_params


# ------------------------------------------------------------------------------------ host-side scoring

CLOUD_POINTS = 1024  # the completion's size: clouds are resampled to it, as the SP networks were trained


def _resampled(points: np.ndarray, seed: int) -> np.ndarray:
    points = np.asarray(points, np.float32)
    if len(points) == 0:
        raise GppError("cannot score grasps or places on an empty cloud")
    rng = np.random.default_rng(seed)
    return points[np.sort(rng.choice(len(points), CLOUD_POINTS, replace=len(points) < CLOUD_POINTS))]


@jax.jit
def _cloud_grasp_inputs(points: jax.Array, poses: jax.Array) -> tuple[jax.Array, jax.Array]:
    mask = jnp.ones(points.shape[0], bool)
    return jax.vmap(lambda pose: grasp_encoding(points, mask, pose))(poses)


def _certain_column(inputs: np.ndarray, occupied: np.ndarray | None = None) -> np.ndarray:
    """inputs (S, N, 3) with a 4th column of certainty 1 (a mesh's cloud is known), 0 on rows of samples
    whose closing region is empty (occupied False), as the SP data store them."""
    column = np.ones(inputs.shape[:2] + (1,), np.float32)
    if occupied is not None:
        column[~np.asarray(occupied, bool)] = 0.0
    return np.concatenate([inputs, column], axis=-1)


@jax.jit
def _cloud_place_inputs(points: jax.Array, poses: jax.Array) -> jax.Array:
    mask = jnp.ones(points.shape[0], bool)
    return jax.vmap(lambda pose: place_encoding(points, mask, pose))(poses)


def score_cloud_grasps(
    points: np.ndarray, world_from_hand: np.ndarray, params: SuccessParams | None = None, seed: int = 0
) -> np.ndarray:
    """Host: P(grasp succeeds) (G,) of (G, 4, 4) hand poses on a (N, 3) cloud [m] (same frame), the cloud
    resampled to 1024 points first (seeded). params: default the shipped grasp network; one that reads the
    points' certainty (`SuccessConfig.certainty_input`) gets 1 for every point (a known cloud: a mesh's)."""
    params = params or load_success(default_sp_weights("grasp"), "grasp")
    poses = np.asarray(world_from_hand, np.float32).reshape(-1, 4, 4)
    if len(poses) == 0:
        return np.zeros(0, np.float32)
    inputs, count = _cloud_grasp_inputs(jnp.asarray(_resampled(points, seed)), jnp.asarray(poses))
    inputs = np.asarray(inputs)
    if params.config.certainty_input:
        inputs = _certain_column(inputs, np.asarray(count) > 0)
    return batched(_predict_jit, params, inputs)


def score_cloud_places(
    points: np.ndarray, placed_from_cloud: np.ndarray, params: SuccessParams | None = None, seed: int = 0
) -> np.ndarray:
    """Host: P(place stable) (P,) of (P, 4, 4) placements of a (N, 3) cloud [m], resampled to the place
    network's input size (seeded). params: default the shipped place network (certainty: as
    score_cloud_grasps)."""
    params = params or load_success(default_sp_weights("place"), "place")
    poses = np.asarray(placed_from_cloud, np.float32).reshape(-1, 4, 4)
    if len(poses) == 0:
        return np.zeros(0, np.float32)
    cloud = _resampled(points, seed)[: params.config.num_points]
    if len(cloud) != params.config.num_points:
        raise GppError(
            f"the place network takes {params.config.num_points} points, the cloud has {len(cloud)}"
        )
    inputs = np.asarray(_cloud_place_inputs(jnp.asarray(cloud), jnp.asarray(poses)))
    if params.config.certainty_input:
        inputs = _certain_column(inputs)
    return batched(_predict_jit, params, inputs, batch_size=64)


def raw_grasp_candidates(points: np.ndarray, normals: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Host: (n, 4, 4) candidate hand poses of the grasp sampler BEFORE its antipodal re-check and collision
    rejection (pairs passing the cone pre-filter, random turn about y and offset along z), so that SP
    predictions can be inspected on failing candidates too. Empty when the cloud has no antipodal pair."""
    from gpp.geometry.grasps import DEFAULT_GRASP_SAMPLER, antipodal_pairs, hand_poses_from_pairs

    rng = np.random.default_rng(seed)
    points = np.asarray(points, np.float64)
    config = DEFAULT_GRASP_SAMPLER
    subset = np.arange(len(points))
    if len(points) > config.max_pair_points:
        subset = np.sort(rng.choice(len(points), config.max_pair_points, replace=False))
    pairs = antipodal_pairs(
        points[subset],
        normals[subset],
        config.antipodal.cos_theta,
        config.antipodal.gripper.max_width,
        prefilter=config.pair_prefilter,
    )
    if len(pairs) == 0 or n <= 0:
        return np.zeros((0, 4, 4))
    chosen = subset[pairs[rng.integers(0, len(pairs), n)]]
    half_depth = config.antipodal.half_extents[2]
    return hand_poses_from_pairs(
        points, chosen, rng.uniform(0.0, 2.0 * np.pi, n), rng.uniform(-half_depth, half_depth, n)
    )
