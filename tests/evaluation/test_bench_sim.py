"""eval/bench_sim.py: the MJX variant strings map onto WorldConfig fields."""

import dataclasses

import pytest
from _eval_scripts import load_eval_script

from gpp.sim.world import WorldConfig


def test_variant_keys_are_world_config_fields():
    bench = load_eval_script("bench_sim")
    fields = bench.parse_variant("v=8,i=3,l=2,p=-1,c=16")
    assert fields == {
        "max_hull_vertices": 8,
        "iterations": 3,
        "ls_iterations": 2,
        "max_geom_pairs": -1,
        "max_contact_points": 16,
    }
    config = dataclasses.replace(WorldConfig(), **fields)
    assert (config.iterations, config.ls_iterations) == (3, 2)
    assert bench.parse_variant("") == {}


@pytest.mark.parametrize("text", ["q=3", "l=x", "l3"])
def test_bad_variant_names_the_valid_keys(text):
    bench = load_eval_script("bench_sim")
    with pytest.raises(ValueError, match=r"\['v', 'i', 'l', 'p', 'c'\]"):
        bench.parse_variant(text)
