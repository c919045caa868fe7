"""A script that runs the data generators with workers > 1 at import time (no `__main__` guard) kills every
spawned worker: the error says so instead of only counting failed attempts."""

import subprocess
import sys
import textwrap

import pytest
from conftest import TINY_COMP

from gpp.perception.checkpoint import save_checkpoint
from gpp.perception.completion import init_completer

PERCEPTION = """
from gpp.perception.data import DataConfig, generate_dataset
config = DataConfig(source="synthetic", num_shards=2, scenes_per_shard=1, max_objects=2, num_points=128,
                    partial_points=32, gt_points=64, min_segment_points=5)
generate_dataset(sys.argv[1], config, workers=2, progress=False, max_attempts=0)
"""

SP = """
from gpp.perception.success_data import SPDataConfig, generate_sp_dataset
config = SPDataConfig(split="test1", num_shards=2, scenes_per_shard=1, grasps_per_object=2,
                      places_per_object=1, perception="gt_segmentation", completer=sys.argv[2])
generate_sp_dataset(sys.argv[1], config, workers=2, progress=False)
"""


@pytest.mark.parametrize("body", [PERCEPTION, SP], ids=["perception", "sp"])
def test_unguarded_script_gets_the_reason(tmp_path, body):
    completer = save_checkpoint(tmp_path / "completer", init_completer(TINY_COMP, 0), dtype="float32")
    script = tmp_path / "unguarded.py"
    script.write_text("import sys\n" + textwrap.dedent(body))
    run = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "data"), str(completer)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode != 0
    # the error's line (a resource-tracker warning about the dead workers may follow it)
    errors = [line for line in run.stderr.splitlines() if line.startswith("gpp.errors.GppError")]
    assert errors and '__name__ == "__main__"' in errors[-1], run.stderr[-2000:]
