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
