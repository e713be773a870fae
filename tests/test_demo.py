"""The city demo's options: defaults, TOML config, command line over config, bad input."""

from __future__ import annotations

import pytest

from game.city_demo import parse_args


def test_defaults_work_with_no_arguments():
    args = parse_args([])
    assert (args.agents, args.frames, args.width, args.height, args.path) == (10_000, 120, 1024, 768, "orbit")
    assert args.character == "default" and args.plugin == [] and args.city is None


def test_config_sets_options_and_the_command_line_wins(tmp_path):
    config = tmp_path / "scene.toml"
    config.write_text('agents = 500\npath = "oval"\nplugin = ["tests.outside.crowd_mood:MoodPlugin"]\n')
    args = parse_args(["--config", str(config), "--agents", "42"])
    assert args.agents == 42 and args.path == "oval"
    assert args.plugin == ["tests.outside.crowd_mood:MoodPlugin"]


def test_bad_config_and_values_are_explained(tmp_path, capsys):
    config = tmp_path / "scene.toml"
    config.write_text("agnets = 5\n")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(config)])
    assert "unknown keys ['agnets']" in capsys.readouterr().err
    config.write_text("agents = [\n")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(config)])
    assert "cannot read config" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--agents", "-3"])
    assert "must be >= 0" in capsys.readouterr().err
