"""reasan-play --terrain: a walk option; a bad kind or another scenario is a one-line error before any work."""

from reasan.cli import play as play_cli


def test_unknown_terrain_names_the_valid_kinds(cli_error):
    msg = cli_error(play_cli.main, ["walk", "--eval", "--terrain", "lava"])
    assert "unknown --terrain 'lava'; valid: flat, rough, slopes, steps" in msg


def test_terrain_is_refused_outside_walk(cli_error):
    msg = cli_error(play_cli.main, ["herding", "--terrain", "rough"])
    assert "--terrain applies to walk only" in msg and "'herding'" in msg
