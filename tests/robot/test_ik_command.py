"""`gpp ik` and the arm picture."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gpp.cli import main  # noqa: E402
from gpp.robot import HOME_Q  # noqa: E402
from gpp.robot.draw import draw_arm  # noqa: E402


def test_ik_command_prints_solutions_and_rejects_bad_input(capsys):
    assert main(["ik", "--pose", "0.39", "0", "0.22", "1", "0", "0", "0", "--hand"]) == 0
    out = capsys.readouterr().out
    assert "8 of 8 solutions valid" in out
    assert "-104.45" in out  # the home configuration's q2 is one of them
    assert main(["ik", "--pose", "2.0", "0", "0.2", "1", "0", "0", "0"]) == 0
    assert "0 of 8 solutions valid" in capsys.readouterr().out
    assert main(["ik", "--pose", "0.4", "0", "0.2", "0", "0", "0", "0"]) == 1
    assert "quaternion" in capsys.readouterr().err


def test_draw_arm_top_and_side(tmp_path):
    fig, axes = plt.subplots(1, 2)
    for ax, plane in zip(axes, ("xy", "xz"), strict=True):
        draw_arm(ax, np.asarray(HOME_Q), plane)
        assert len(ax.patches) == 8 + 4  # capsules and gripper boxes
    x_min, x_max = axes[0].get_xlim()
    assert x_min < 0.0 and x_max > 0.39  # base to gripper
    fig.savefig(tmp_path / "arm.png")
    plt.close(fig)
    assert (tmp_path / "arm.png").stat().st_size > 1000
