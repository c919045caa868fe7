"""eval/bottle_axes.py: where an upright goal built from an axis estimate puts the true bottle, and a
one-scene run on ground-truth clouds, where the estimate is exact (3 s)."""

import json

import numpy as np
import pytest
from _eval_scripts import load_eval_script

from gpp.tasks.placement import rotation_between
from gpp.transforms import np_pose


def _module():
    return load_eval_script("bottle_axes")


def test_landing_of_exact_swapped_and_shifted_estimates():
    module = _module()
    lying = np_pose(rotation_between([0, 0, 1], [1, 0, 0]), [0.4, 0.1, 0.035])  # bottle on its side
    axis, bottom = lying[:3, 2], lying[:3, 3]
    target = np.array([0.5, -0.2, 0.01])
    tilt, horizontal, vertical = module.landing(axis, bottom, lying, target)
    assert tilt == pytest.approx(0.0, abs=1e-6) and horizontal < 1e-9 and abs(vertical) < 1e-9
    # ends swapped: the goal turns the neck down; the bottom lands a bottle length above the target
    top = bottom + 0.2 * axis
    tilt, horizontal, vertical = module.landing(-axis, top, lying, target)
    assert tilt == pytest.approx(180.0, abs=1e-6) and vertical == pytest.approx(0.2, abs=1e-9)
    # a bottom estimated 1 cm off along the table moves the landing 1 cm the other way
    tilt, horizontal, vertical = module.landing(axis, bottom + [0, 0.01, 0], lying, target)
    assert tilt == pytest.approx(0.0, abs=1e-6) and horizontal == pytest.approx(0.01, abs=1e-9)


def test_ground_truth_clouds_give_exact_estimates(tmp_path):
    module = _module()
    out = tmp_path / "axes.json"
    module.main(module.Args(out=out, episodes=1, perception="gt"))
    record = json.loads(out.read_text())
    truth = record["summary"]["true surface"]
    assert truth["bottles"] >= 1 and truth["ends_swapped"] == 0.0 and truth["would_pass_judge"] == 1.0
    assert record["summary"]["planning cloud"]["ends_swapped"] == 0.0
