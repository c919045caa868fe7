"""eval/perception.py's --symmetries override: the one-view segmenter takes the checkpoint's one-view
temperature; a count without a fitted temperature is refused unless only speed is measured."""

import pytest
from _eval_scripts import load_eval_script

from gpp.errors import GppError
from gpp.perception.checkpoint import load_checkpoint, perception_weights, read_config


def test_symmetries_override_takes_the_fitted_temperature_or_refuses():
    script = load_eval_script("perception")
    path = perception_weights("segmentation")
    shipped = load_checkpoint(path, "segmentation")
    assert shipped.config.symmetries == 8
    one = script._with_symmetries(shipped, path, script.Args(symmetries=1))
    assert one.config.symmetries == 1
    one_view = read_config(path)[2]["temperature_one_view"]
    assert one.config.temperature == one_view != shipped.config.temperature
    assert script._with_symmetries(shipped, path, script.Args(symmetries=8)) is shipped
    with pytest.raises(GppError, match="no temperature fitted for 4 symmetries"):
        script._with_symmetries(shipped, path, script.Args(symmetries=4))
    speed = script._with_symmetries(shipped, path, script.Args(symmetries=4, speed_only=True))
    assert speed.config.symmetries == 4 and speed.config.temperature == shipped.config.temperature
