"""``swarmlink game``: a game file or a built-in, learned and printed beside its reference."""

from __future__ import annotations

import json

import pytest

from controllers.game_spec import builtin_names, load_game
from ground.cli import main as cli


def run_json(capsys, *argv) -> tuple[int, dict]:
    code = cli.main(["game", *argv, "--json"])
    return code, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("name", builtin_names())
def test_every_built_in_game_learns_its_reference(capsys, name):
    code, out = run_json(capsys, name)
    assert code == 0 and out["learned"]["converged"]
    assert max(out["relative_error"]) <= 1e-4
    spec = load_game(name)
    assert out["reference"]["kind"] == ("expected" if spec.game.parameters else "riccati")
    assert out["game"]["kind"] == spec.game.kind


def test_the_options_change_the_method_and_the_text_shows_both_columns(capsys):
    code, mc = run_json(capsys, "aircraft_weather", "--monte-carlo", "50")
    assert code == 0 and mc["learned"]["cost"]["method"] == "monte_carlo"
    assert mc["learned"]["cost"]["points_per_interval"] == 50
    code, mp = run_json(capsys, "aircraft_weather", "--points", "5")
    assert mp["learned"]["cost"]["points_per_interval"] == 5
    assert mp["relative_error"][0] < mc["relative_error"][0]
    assert cli.main(["game", "aircraft", "--off-policy"]) == 0
    text = capsys.readouterr().out
    assert "off-policy" in text and "learned" in text and "reference" in text
    assert "P[0,0]" in text


def test_bad_games_exit_2_with_what_was_expected(capsys, tmp_path):
    bad = tmp_path / "g.toml"
    bad.write_text('kind = "zero_sum"\na = [[-1.0]]\nb = [[1.0]]\nc = [[1.0]]\nq = [[1.0]]\n'
                   'r = [[1.0]]\ngamma = 0.5\n')
    assert cli.main(["game", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gamma: expected a level above the smallest feasible one " \
        "(0.707107), found 0.5" in err[0]
    bad.write_text('kind = "nash"\na = [[0.0]]\n[[player]]\nb = [[1.0]]\nq = [[1.0, true]]\n'
                   'r = [[[1.0]]]\n[learn]\nbasis_degree = 3\nwhat = 1\n')
    assert cli.main(["game", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "player[0].q: expected a matrix" in err
    assert "learn.basis_degree: expected an even degree" in err
    assert "learn.what: expected a known key" in err
    assert cli.main(["game", "no-such-game"]) == 2
    assert "expected a TOML file or a built-in game (aircraft" in capsys.readouterr().err
    assert cli.main(["game", "aircraft_weather", "--off-policy"]) == 2
    assert "off_policy: expected a game at a fixed parameter" in capsys.readouterr().err
