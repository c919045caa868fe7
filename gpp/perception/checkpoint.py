"""Checkpoints of the perception networks: a directory with params.msgpack (flax msgpack, no pickle) and
config.json (the frozen config, the network kind, training metadata), and the shipped-weight loaders."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx, serialization

from gpp.errors import GppError, unknown_name
from gpp.perception.completion import CompleterParams, CompletionConfig, complete, init_completer
from gpp.perception.segmentation import SegmentationConfig, SegmenterParams, init_segmenter, segment

FORMAT_VERSION = 1
WEIGHTS_DIR = Path(__file__).resolve().parents[2] / "assets" / "weights"
_KINDS: dict[str, tuple[type, Callable]] = {
    "segmentation": (SegmentationConfig, init_segmenter),
    "completion": (CompletionConfig, init_completer),
}


def _config_to_json(config: Any) -> dict:
    return {
        f.name: (list(v) if isinstance(v := getattr(config, f.name), tuple) else v)
        for f in dataclasses.fields(config)
    }


def _config_from_json(cls: type, values: dict, source: Path) -> Any:
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise GppError(f"{source}: unknown config fields {unknown}; valid fields: {', '.join(names)}")
    kwargs = {k: (tuple(v) if isinstance(v, list) else v) for k, v in values.items()}
    return cls(**kwargs)


def save_checkpoint(
    path: str | Path,
    params: SegmenterParams | CompleterParams,
    metadata: dict | None = None,
    dtype: str = "float16",
) -> Path:
    """Write params into directory path (created): params.msgpack with arrays cast to dtype (float16 halves
    the shipped size; loading casts back to float32) and config.json. Returns the directory."""
    kind = "segmentation" if isinstance(params, SegmenterParams) else "completion"
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    pure = jax.tree.map(lambda x: np.asarray(x, dtype=dtype), nnx.to_pure_dict(params.state))
    (path / "params.msgpack").write_bytes(serialization.msgpack_serialize(pure))
    document = {
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "config": _config_to_json(params.config),
        "metadata": metadata or {},
    }
    (path / "config.json").write_text(json.dumps(document, indent=2) + "\n")
    return path


def read_config(path: str | Path) -> tuple[str, Any, dict]:
    """(kind, config, metadata) of checkpoint directory path; GppError naming the file when malformed."""
    config_file = Path(path) / "config.json"
    if not config_file.is_file():
        raise GppError(f"checkpoint config not found: {config_file}")
    try:
        document = json.loads(config_file.read_text())
        kind = document["kind"]
        cls, _ = _KINDS[kind]
        config = _config_from_json(cls, document["config"], config_file)
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise GppError(
            f"malformed checkpoint config {config_file}: {error!r}; expected format_version, kind "
            f"({', '.join(_KINDS)}), config, metadata"
        ) from error
    return kind, config, document.get("metadata", {})


def load_checkpoint(
    path: str | Path, expected_kind: str | None = None, config: Any = None
) -> SegmenterParams | CompleterParams:
    """Params from checkpoint directory path. config, if given, must equal the stored one (ignoring the
    calibration fields); every array must match the shapes the config implies. Errors name the file."""
    path = Path(path)
    kind, stored, _ = read_config(path)
    if expected_kind is not None and kind != expected_kind:
        raise GppError(f"{path / 'config.json'} holds a {kind} network, expected {expected_kind}")
    if config is not None:
        # calibration and inference settings, not the architecture: a checkpoint resumes under other ones
        settings = {
            "temperature",
            "calibration_scale",
            "calibration_bias",
            "symmetries",
            "merge_observed",
            "observed_certainty",
        }
        a, b = _config_to_json(stored), _config_to_json(config)
        diff = sorted(k for k in a if k not in settings and a[k] != b.get(k))
        if diff:
            raise GppError(
                f"{path / 'config.json'} does not match the requested config in "
                + ", ".join(f"{k} (file {a[k]!r}, requested {b.get(k)!r})" for k in diff)
            )
    params_file = path / "params.msgpack"
    if not params_file.is_file():
        raise GppError(f"checkpoint params not found: {params_file}")
    try:
        restored = serialization.msgpack_restore(params_file.read_bytes())
    except Exception as error:  # msgpack raises several unrelated types on corrupt data
        raise GppError(f"cannot read checkpoint params {params_file}: {error!r}") from error
    _, init = _KINDS[kind]
    params = jax.eval_shape(lambda: init(stored))
    expected = nnx.to_pure_dict(params.state)
    check_params_match(expected, restored, params_file, path / "config.json")
    arrays = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), restored)
    state = params.state
    nnx.replace_by_pure_dict(state, arrays)
    return params.replace(state=state)


def check_params_match(expected: Any, restored: Any, params_file: Path, config_file: Path) -> None:
    """Raise GppError unless `restored` (msgpack dict) has exactly the arrays and shapes of `expected`."""
    flat_expected = dict(_flatten(expected))
    flat_restored = dict(_flatten(restored))
    if set(flat_expected) != set(flat_restored):
        missing = sorted(set(flat_expected) - set(flat_restored))[:3]
        extra = sorted(set(flat_restored) - set(flat_expected))[:3]
        raise GppError(
            f"{params_file} does not match {config_file}: missing arrays {missing}, unexpected arrays {extra}"
        )
    for key, leaf in flat_expected.items():
        if tuple(np.shape(flat_restored[key])) != tuple(leaf.shape):
            raise GppError(
                f"{params_file} does not match {config_file}: array {key} has shape "
                f"{np.shape(flat_restored[key])}, the config implies {tuple(leaf.shape)}"
            )


def _flatten(tree: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(tree, dict):
        out: list[tuple[str, Any]] = []
        for key, value in tree.items():
            out.extend(_flatten(value, f"{prefix}/{key}" if prefix else str(key)))
        return out
    return [(prefix, tree)]


def default_weights(kind: str, task: str = "packing") -> Path:
    """Shipped weights directory of kind for a task: assets/weights/<kind>/<task>, else .../<kind>/default."""
    task_dir = WEIGHTS_DIR / kind / task
    return task_dir if (task_dir / "config.json").is_file() else WEIGHTS_DIR / kind / "default"


# Shipped weight sets per network kind (assets/weights/<kind>/<name>/). "default" is what every command uses
# unless told otherwise. "dgcnn" is the point-network segmenter (BoNet-style slots on a DGCNN backbone) that
# was the default until the eighteenth session, when the height-map segmenter replaced it; every episode
# column committed under docs/results was perceived with it.
WEIGHT_SETS = {"segmentation": ("default", "dgcnn"), "completion": ("default",)}


def perception_weights(kind: str, weights: str = "default", task: str = "packing") -> Path:
    """Checkpoint directory of a perception network: weights is a shipped set of WEIGHT_SETS[kind]
    ("default": default_weights(kind, task)) or the path of a checkpoint directory (config.json and
    params.msgpack, e.g. written by train/perception_train.py). GppError names the valid sets otherwise."""
    if kind not in WEIGHT_SETS:
        raise unknown_name("perception network kind", kind, list(WEIGHT_SETS))
    if weights == "default":
        return default_weights(kind, task)
    if weights in WEIGHT_SETS[kind]:
        return WEIGHTS_DIR / kind / weights
    path = Path(weights)
    if (path / "config.json").is_file():
        return path
    raise GppError(
        f"{kind} weights {weights!r} are neither a shipped set ({', '.join(WEIGHT_SETS[kind])}) nor a "
        f"checkpoint directory ({path / 'config.json'} is missing)"
    )


# config fields added after the first digests, with their defaults (see weights_digest): the completer's
# observed merge (nineteenth session), the SP networks' label (twentieth) and certainty column (twenty-third)
_ADDED_LATER = {
    "merge_observed": False,
    "observed_certainty": 1.0,
    "label": "judge",
    "certainty_input": False,
}


def weights_digest(path: str | Path) -> str:
    """The first 12 hex digits of the SHA-256 of a checkpoint's network config (config.json's "config":
    architecture and inference settings such as the temperature and symmetries, not the training metadata)
    and its params.msgpack: what names the networks in results keys, so that runs with other weights or
    settings never resume (or mix with) each other's episodes. Read anew on every call (a few ms for the
    shipped weights): a checkpoint rewritten in place gets its new digest."""
    path = Path(path)
    params_file = path / "params.msgpack"
    if not params_file.is_file():
        raise GppError(f"checkpoint params not found: {params_file}")
    try:
        config = json.loads((path / "config.json").read_text())["config"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as error:
        raise GppError(f"cannot read the network config of {path / 'config.json'}: {error!r}") from error
    # config fields added after the first digests were taken are left out while at their defaults, so a
    # network's digest (and the results keyed by it) stays what it was
    config = {k: v for k, v in config.items() if not (k in _ADDED_LATER and v == _ADDED_LATER[k])}
    digest = hashlib.sha256(json.dumps(config, sort_keys=True, separators=(",", ":")).encode())
    with open(params_file, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()[:12]


def load_segmenter(
    path: str | Path | None = None, task: str = "packing", batched: bool = True
) -> tuple[Callable[[jax.Array], Any], SegmenterParams]:
    """Ready inference from a checkpoint (default: the shipped weights for task).

    Returns (fn, params): fn(clouds (B, N, 3)) -> Segmentation with a leading batch axis (batched=True), or
    fn(cloud (N, 3)) -> Segmentation (batched=False); jitted. The task's threshold is applied.
    """
    from gpp.perception.segmentation import TASK_THRESHOLD

    params = load_checkpoint(path or default_weights("segmentation", task), "segmentation")
    if path is None and task in TASK_THRESHOLD:
        params = params.replace(config=dataclasses.replace(params.config, threshold=TASK_THRESHOLD[task]))
    fn = jax.vmap(segment, in_axes=(None, 0)) if batched else segment
    jitted = jax.jit(fn)
    return (lambda clouds: jitted(params, clouds)), params


def with_observed_merge(params: CompleterParams, path: str | Path) -> CompleterParams:
    """The completer of checkpoint `path` with its output merged with the observed segment
    (CompletionConfig.merge_observed) and the calibration fitted for that, kept in the checkpoint's metadata
    under "observed_merge" by train/completion_calibrate.py (as the segmenter keeps its one-view
    temperature); a checkpoint whose config already merges is returned as it is."""
    if params.config.merge_observed:
        return params
    path = Path(path)
    fitted = read_config(path)[2].get("observed_merge")
    if not fitted:
        raise GppError(
            f"{path / 'config.json'} has no calibration for the observed merge (metadata 'observed_merge'): "
            "fit one with train/completion_calibrate.py --merge-observed True"
        )
    try:
        names = ("calibration_scale", "calibration_bias", "observed_certainty")
        settings = {name: float(fitted[name]) for name in names}
    except (KeyError, TypeError, ValueError) as error:
        raise GppError(f"malformed 'observed_merge' in {path / 'config.json'}: {error!r}") from error
    return params.replace(config=dataclasses.replace(params.config, merge_observed=True, **settings))


def load_completer(
    path: str | Path | None = None, task: str = "packing", batched: bool = True, merge_observed: bool = False
) -> tuple[Callable[[jax.Array], Any], CompleterParams]:
    """Ready inference from a checkpoint (default: the shipped weights for task); merge_observed: merged with
    the observed segment (`with_observed_merge`).

    Returns (fn, params): fn(segments (B, n, 3)) -> Completion with a leading batch axis (batched=True), or
    fn(segment (n, 3)) -> Completion (batched=False); jitted.
    """
    path = path or default_weights("completion", task)
    params = load_checkpoint(path, "completion")
    if merge_observed:
        params = with_observed_merge(params, path)
    fn = jax.vmap(complete, in_axes=(None, 0)) if batched else complete
    jitted = jax.jit(fn)
    return (lambda segments: jitted(params, segments)), params
