"""Checkpoints round-trip; the loaders refuse missing, corrupt and mismatched files with the file's name."""

import dataclasses
import json

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import TINY_COMP, TINY_SEG, blob_scene

from gpp.errors import GppError
from gpp.perception.checkpoint import load_checkpoint, load_completer, load_segmenter, save_checkpoint
from gpp.perception.completion import init_completer
from gpp.perception.segmentation import init_segmenter, segment


def test_round_trip_and_ready_functions(tmp_path, rng):
    params = init_segmenter(TINY_SEG, seed=4)
    save_checkpoint(tmp_path / "seg", params, {"note": "test"})
    fn, loaded = load_segmenter(tmp_path / "seg")
    assert loaded.config == TINY_SEG
    cloud = jnp.asarray(blob_scene(rng, 128, 2)[0])
    # float16 storage: probabilities agree to about 1e-3.
    np.testing.assert_allclose(fn(cloud[None]).probs[0], segment(params, cloud).probs, atol=5e-3)
    comp = init_completer(TINY_COMP, seed=5)
    save_checkpoint(tmp_path / "comp", comp)
    fn, loaded = load_completer(tmp_path / "comp")
    assert fn(jnp.zeros((2, 64, 3))).points.shape == (2, 64, 3)


def test_missing_files_are_named(tmp_path):
    with pytest.raises(GppError, match="config.json"):
        load_segmenter(tmp_path / "nowhere")
    save_checkpoint(tmp_path / "seg", init_segmenter(TINY_SEG))
    (tmp_path / "seg" / "params.msgpack").unlink()
    with pytest.raises(GppError, match="params.msgpack"):
        load_segmenter(tmp_path / "seg")


def test_mismatched_config_is_refused(tmp_path):
    save_checkpoint(tmp_path / "seg", init_segmenter(TINY_SEG))
    with pytest.raises(GppError, match="global_width"):
        load_checkpoint(tmp_path / "seg", config=dataclasses.replace(TINY_SEG, global_width=64))
    with pytest.raises(GppError, match="segmentation network, expected completion"):
        load_completer(tmp_path / "seg")
    # A config.json edited to another architecture no longer matches the stored arrays.
    document = json.loads((tmp_path / "seg" / "config.json").read_text())
    document["config"]["head_widths"] = [48]
    (tmp_path / "seg" / "config.json").write_text(json.dumps(document))
    with pytest.raises(GppError, match=r"params\.msgpack does not match .*config\.json"):
        load_segmenter(tmp_path / "seg")
    document["config"]["no_such_field"] = 1
    (tmp_path / "seg" / "config.json").write_text(json.dumps(document))
    with pytest.raises(GppError, match="no_such_field"):
        load_segmenter(tmp_path / "seg")


def test_corrupt_files_are_refused(tmp_path):
    save_checkpoint(tmp_path / "comp", init_completer(TINY_COMP))
    (tmp_path / "comp" / "params.msgpack").write_bytes(b"\x00not msgpack")
    with pytest.raises(GppError, match="params.msgpack"):
        load_completer(tmp_path / "comp")
    (tmp_path / "comp" / "config.json").write_text("{not json")
    with pytest.raises(GppError, match="malformed checkpoint config"):
        load_completer(tmp_path / "comp")


def test_weights_digest_names_parameters_and_inference_settings_not_metadata(tmp_path):
    from gpp.perception.checkpoint import weights_digest

    path = save_checkpoint(tmp_path / "seg", init_segmenter(TINY_SEG), {"note": "a"})
    first = weights_digest(path)
    document = json.loads((path / "config.json").read_text())
    document["metadata"]["note"] = "b"  # training notes do not change what the network computes
    (path / "config.json").write_text(json.dumps(document))
    assert weights_digest(path) == first
    document["config"]["temperature"] = 0.5  # the calibration does
    (path / "config.json").write_text(json.dumps(document))
    assert weights_digest(path) != first
    save_checkpoint(path, init_segmenter(TINY_SEG, seed=1), {"note": "a"})  # and so do the parameters
    assert weights_digest(path) != first
    (path / "params.msgpack").unlink()
    with pytest.raises(GppError, match="params not found"):
        weights_digest(path)


def test_merge_observed_is_an_inference_setting(tmp_path):
    """A completer checkpoint resumes under other merge settings, and a config.json without the fields
    (written before they existed) loads with the merge off."""
    save_checkpoint(tmp_path / "comp", init_completer(TINY_COMP))
    merged = dataclasses.replace(TINY_COMP, merge_observed=True, observed_certainty=0.9)
    assert load_checkpoint(tmp_path / "comp", config=merged).config.merge_observed is False
    document = json.loads((tmp_path / "comp" / "config.json").read_text())
    for name in ("merge_observed", "observed_certainty"):
        document["config"].pop(name)
    (tmp_path / "comp" / "config.json").write_text(json.dumps(document))
    assert load_completer(tmp_path / "comp") is not None
    assert load_checkpoint(tmp_path / "comp").config == TINY_COMP


def test_digest_leaves_out_later_fields_at_their_defaults(tmp_path):
    """A completer written before merge_observed existed keeps its digest when rewritten with the fields at
    their defaults; the merge on is another network."""
    from gpp.perception.checkpoint import weights_digest

    path = save_checkpoint(tmp_path / "comp", init_completer(TINY_COMP))
    with_fields = weights_digest(path)
    document = json.loads((path / "config.json").read_text())
    for name in ("merge_observed", "observed_certainty"):
        document["config"].pop(name)
    (path / "config.json").write_text(json.dumps(document))
    assert weights_digest(path) == with_fields
    merged = init_completer(dataclasses.replace(TINY_COMP, merge_observed=True))
    assert weights_digest(save_checkpoint(tmp_path / "merged", merged)) != with_fields


def test_observed_merge_takes_the_calibration_recorded_in_the_metadata(tmp_path):
    from gpp.perception.checkpoint import with_observed_merge

    path = save_checkpoint(tmp_path / "comp", init_completer(TINY_COMP))
    params = load_checkpoint(path)
    with pytest.raises(GppError, match="no calibration for the observed merge"):
        with_observed_merge(params, path)
    fitted = {"calibration_scale": 1.2, "calibration_bias": -0.5, "observed_certainty": 0.97}
    path = save_checkpoint(tmp_path / "comp", init_completer(TINY_COMP), {"observed_merge": fitted})
    merged = with_observed_merge(load_checkpoint(path), path)
    assert merged.config == dataclasses.replace(TINY_COMP, merge_observed=True, **fitted)
    assert with_observed_merge(merged, path) is merged
    fn, loaded = load_completer(path, merge_observed=True)
    assert loaded.config.merge_observed
    out = fn(jnp.zeros((2, TINY_COMP.num_points_in, 3)) + jnp.float32([0.4, 0.0, -0.05]))
    assert out.observed.shape == (2, TINY_COMP.num_points_out)
    save_checkpoint(path, init_completer(TINY_COMP), {"observed_merge": {"calibration_scale": 1.0}})
    with pytest.raises(GppError, match="malformed 'observed_merge'"):
        with_observed_merge(load_checkpoint(path), path)
