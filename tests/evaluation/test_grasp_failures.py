"""eval/grasp_failures.py: the totals of synthetic rows (fast) and one tiny real run (slow)."""

import json

import pytest
from _eval_scripts import load_eval_script


def _module():
    return load_eval_script("grasp_failures")


def _row(variant, reasons, first, sensed=(0, 0, 0), sensed_ok=(0, 0, 0)):
    geometry = {
        "within_beta": 0.5,
        "mean_distance_mm": 3.0,
        "normal_error_deg_median": 20.0,
        "normals_flipped": 0.1,
        "centroid_offset_mm": [1.0, 0.0, -1.0],
    }
    return {
        "variant": variant,
        "sampled": 10,
        "feasible_start": sum(reasons),
        "reasons_start": list(reasons),
        "first_direct": first,
        "sensed_contacts_start": list(sensed),
        "sensed_contacts_success": list(sensed_ok),
        "geometry": geometry,
    }


def test_totals_pool_reasons_and_average_per_object_success():
    gf = _module()
    rows = [
        _row("a", [2, 0, 1, 0, 0, 0, 1], 0, (4, 0, 0), (2, 0, 0)),
        _row("a", [0, 0, 0, 0, 0, 0, 2], 6),
        _row("a", [0] * 7, None),
    ]
    total = gf.totals(rows, ["a"])["a"]
    assert total["feasible_start"] == 6
    assert total["reason_fractions"][0] == pytest.approx(2 / 6, abs=1e-4)
    assert total["reason_fractions"][-1] == pytest.approx(3 / 6, abs=1e-4)
    assert total["success_per_object"] == pytest.approx((0.5 + 0.0) / 2)  # objects with feasible grasps
    assert total["objects_with_direct_grasp"] == 2 and total["first_direct_success"] == pytest.approx(0.5)
    assert total["sensed_contacts"] == {"grasps": [4, 0, 0], "successes": [2, 0, 0]}
    assert "a " in gf.format_table({"totals": {"a": total}})


@pytest.mark.slow
def test_one_scene_run_writes_consistent_results(tmp_path):
    gf = _module()
    args = gf.Args(out=str(tmp_path), episodes=1, grasps=32, variants="gt,observed")
    assert gf.main(args) == 0
    result = json.loads((tmp_path / "grasp_failures.json").read_text())
    assert (tmp_path / "grasp_failures.png").is_file()
    assert set(result["totals"]) == {"gt", "observed"}
    for row in result["objects"]:
        assert sum(row["reasons_start"]) == row["feasible_start"] <= row["sampled"] <= 32
        assert sum(row["sensed_contacts_start"]) == row["feasible_start"]
        if row["variant"] == "gt":
            assert row["geometry"]["within_beta"] == 1.0
    with pytest.raises(Exception, match="unknown variant"):
        gf.analyse(gf.Args(out=str(tmp_path), variants="nonsense"))
