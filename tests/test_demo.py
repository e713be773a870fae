"""The city demo's options and keys: defaults, TOML config, command line over config, bad input, README."""

from __future__ import annotations

from pathlib import Path

import pytest

from game import keys, options
from game.city_demo import parse_args


def test_defaults_work_with_no_arguments():
    args = parse_args([])
    assert (args.agents, args.frames, args.width, args.height, args.path) == (10_000, 120, 1024, 768, "orbit")
    assert args.character == ["crowd"] and args.plugin == [] and args.city is None


def test_config_sets_options_and_the_command_line_wins(tmp_path):
    config = tmp_path / "scene.toml"
    config.write_text('agents = 500\npath = "oval"\nplugin = ["tests.outside.crowd_mood:MoodPlugin"]\n')
    args = parse_args(["--config", str(config), "--agents", "42"])
    assert args.agents == 42 and args.path == "oval"
    assert args.plugin == ["tests.outside.crowd_mood:MoodPlugin"]


def test_several_characters_come_from_repeated_flags_or_a_toml_list(tmp_path):
    assert parse_args(["--character", "default:tall", "--character", "hero.npz:weight=0.3"]).character == \
        ["default:tall", "hero.npz:weight=0.3"]
    config = tmp_path / "scene.toml"
    config.write_text('character = ["crowd", "default:teen:weight=0.5"]\n')
    assert parse_args(["--config", str(config)]).character == ["crowd", "default:teen:weight=0.5"]


def test_bad_config_and_values_are_explained(tmp_path, capsys):
    config = tmp_path / "scene.toml"
    config.write_text("agnets = 5\n")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(config)])
    assert "unknown key 'agnets'" in capsys.readouterr().err
    config.write_text("agents = [\n")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(config)])
    assert "cannot read config" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--agents", "-3"])
    assert "must be >= 0" in capsys.readouterr().err


@pytest.mark.parametrize("text, message", [
    ('agents = "many"', "agents must be int"),
    ('width = "x"', "width must be int"),
    ("plugin = 5", "plugin must be a string or a list of strings"),
    ('path = "spiral"', "path must be one of"),
    ("activation = nan", "activation must be finite"),
    ("headless = 1", "headless must be bool"),
    ("seed = -1", "seed must be >= 0"),
])
def test_config_values_are_type_checked_by_the_options_table(tmp_path, capsys, text, message):
    config = tmp_path / "scene.toml"
    config.write_text(text + "\n")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(config)])
    assert message in capsys.readouterr().err


def test_config_that_is_not_utf8_is_refused_in_one_line(tmp_path, capsys):
    config = tmp_path / "scene.toml"
    config.write_bytes(b"agents = 5 # \xff\xfe\n")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(config)])
    assert "cannot read config" in capsys.readouterr().err


def test_config_keys_with_dashes_and_integers_for_floats(tmp_path):
    config = tmp_path / "scene.toml"
    config.write_text("activation = 20\nheadless = true\n")
    args = parse_args(["--config", str(config)])
    assert args.activation == 20.0 and isinstance(args.activation, float) and args.headless is True


def test_every_option_has_a_flag_and_the_readme_lists_the_table():
    flags = {o.flag for o in options.OPTIONS}
    assert len(flags) == len(options.OPTIONS)
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    assert options.markdown() in readme, "README option list is out of date: paste `python -m game.options`"
    assert keys.markdown() in readme, "README key list is out of date"


def test_help_lists_every_option(capsys):
    """``--help`` prints (a literal % in a help text once broke argparse's formatting) and names every flag."""
    with pytest.raises(SystemExit) as exit_:
        parse_args(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert all(o.flag in text for o in options.OPTIONS) and "100/25/9/4% of the" in text


def test_key_map_declares_each_key_and_action_once():
    assert len({k.key for k in keys.KEYS}) == len(keys.KEYS)
    assert len({k.action for k in keys.KEYS}) == len(keys.KEYS)
    assert "H" in keys.help_text() and "F12" in keys.help_text()
