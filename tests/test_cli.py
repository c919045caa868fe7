"""The `gpp` entry point: usage, unknown commands."""

from gpp import cli


def test_usage_lists_commands(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: gpp COMMAND" in out
    for name in cli.available_commands():
        assert name in out


def test_unknown_command_lists_valid_ones(capsys):
    assert cli.main(["no-such-command"]) == 2
    err = capsys.readouterr().err
    assert "unknown command 'no-such-command'" in err
    assert "valid commands" in err


def test_a_negative_seed_is_a_clear_error_for_every_command_that_takes_one(capsys, tmp_path):
    mesh = ["--mesh", str(tmp_path / "m.obj")]
    extra = {
        "plan": [*mesh, "--start", "0.4 0 0 1 0 0 0", "--goal", "0.4 0 0 1 0 0 0"],
        "grasps": mesh,
        "places": mesh,
        "perceive": ["--scene", str(tmp_path)],
    }
    for name in ("scene", "objects", "eval", "plan", "grasps", "places", "perceive"):
        assert cli.main([name, "--seed", "-1", "--out", str(tmp_path / name), *extra.get(name, [])]) == 1
        assert f"gpp {name}: error: --seed must be >= 0, got -1" in capsys.readouterr().err


def test_the_scripts_print_a_gpp_error_as_one_line(monkeypatch, capsys):
    import dataclasses

    from gpp.errors import GppError, run_script

    @dataclasses.dataclass(frozen=True)
    class Args:
        n: int = 1

    def main(args):
        if args.n < 0:
            raise GppError(f"n must be >= 0, got {args.n}")
        return None

    monkeypatch.setattr("sys.argv", ["eval/some_script.py", "--n", "-2"])
    assert run_script(main, Args) == 1
    assert capsys.readouterr().err == "some_script: error: n must be >= 0, got -2\n"
    monkeypatch.setattr("sys.argv", ["eval/some_script.py"])
    assert run_script(main, Args) == 0
