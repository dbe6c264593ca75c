"""``swarmlink margins``: the graph from the command line, text or JSON, bad input exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ground.cli import main as cli


def test_json_of_a_tree_pinned_at_its_root(capsys):
    assert cli.main(["margins", "--edges", "1-2,1-3,3-4", "--pinned", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lambda_r"] == pytest.approx(1.0) and out["spanning_tree"] is True
    assert out["phase_margin_deg"] == pytest.approx(60.0)
    assert out["gain_margin_low"] == pytest.approx(0.5)
    assert out["eigenvalues"] == [[pytest.approx(1.0), 0.0]] * 4


def test_no_spanning_tree_prints_no_guarantee(capsys):
    assert cli.main(["margins", "--edges", "1-2,3-4", "--pinned", "1"]) == 0  # 3, 4 unreached
    text = capsys.readouterr().out
    assert "spanning tree no" in text and "phase margin none guaranteed" in text


@pytest.mark.parametrize("argv,needle", [
    (["--edges", "\u00b2-1", "--pinned", "1"], "--edges: expected J-I pairs"),  # no traceback
    (["--edges", "1x2", "--pinned", "1"], "--edges: expected J-I pairs"),
    (["--edges", "1-1", "--pinned", "1"], "edges between two agents"),
    (["--edges", "1-2", "--pinned", "a"], "--pinned: expected a comma-separated list"),
    # the hardening issue's cases: margins does what its help says
    (["--edges", "1-2", "--pinned", "3"], "--pinned: expected agents of --edges (1, 2), found 3"),
    (["--edges", "1-2", "--pinned", "1", "--gain", "3"], "--gain: expected only with --simulate"),
    (["--edges", "1-2", "--pinned", "1", "--q", "2"],
     "--q: expected only with --simulate or --dt"),
    (["--edges", "1-2", "--pinned", "1", "--dt", "0"], "--dt: expected a step above 0"),
    (["--edges", "1-2", "--pinned", "1", "--dt", "nan"], "--dt: expected a step above 0"),
    (["--edges", "1-2", "--pinned", "1", "--set", "run.seed=2"],
     "--set: expected only with --scenario"),
    (["--edges", "1-2", "--pinned", "1", "--simulate", "--q", "-1"],
     "--q: expected above 0 and at most 1e6, found -1.0"),
    (["--edges", "1-2", "--pinned", "1", "--simulate", "--delay-s", "nan"],
     "--delay-s: expected 0-60 s, found nan"),
    (["--edges", "1-2", "--pinned", ""], "--pinned: expected the agents"),
])
def test_bad_graphs_get_one_line_and_exit_2(capsys, argv, needle):
    assert cli.main(["margins", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_the_sampled_margins_are_the_loops_as_it_runs(capsys):
    """--dt: the exact margins of the discrete design sampled at that step; a scenario's own
    step, weights and design by default (formation5 at 1 s: stable, where the continuous
    gains sampled are not)."""
    from controllers.cooperative import Graph
    from controllers.formation import sampled_plant
    from controllers.sampled import sampled_lqr_gain, sampled_margins

    assert cli.main(["margins", "--edges", "1-2,2-3,3-2", "--pinned", "1", "--dt", "0.2",
                     "--q", "2", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["sampled"]
    ad, bd = sampled_plant(0.2)
    g = Graph.from_edges([(1, 2), (2, 3), (3, 2)], [1])
    want = sampled_margins(g, ad, bd, sampled_lqr_gain(ad, bd, 2.0 * np.eye(4), np.eye(2), 0.2))
    assert got == pytest.approx({**want.to_json(), "dt_s": 0.2})
    assert cli.main(["margins", "--scenario", "formation5", "--set", "run.dt_s=1.0"]) == 0
    text = capsys.readouterr().out
    assert "sampled every 1 s (neighbours one tick late): spectral radius 0.4221" in text
    assert cli.main(["margins", "--scenario", "formation5", "--set", "run.dt_s=1.0",
                     "--set", 'cooperative.plant="continuous"']) == 0
    assert "sampled every 1 s: unstable (spectral radius 1.297)" in capsys.readouterr().out


def test_simulate_writes_the_report_and_the_plot(tmp_path, capsys):
    out = tmp_path / "m"
    assert cli.main(["margins", "--edges", "1-2,2-3", "--pinned", "1", "--simulate",
                     "--out", str(out), "--t-end-s", "30"]) == 0
    report = json.loads((out / "margins.json").read_text())
    assert report["simulation"]["converged"] is True and report["lambda_r"] == pytest.approx(1.0)
    assert set(report["simulation"]["final_errors"]) == {"1", "2", "3"}
    assert (out / "sync_errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    late = tmp_path / "late"  # a delay far past the margin: reported, not hidden
    assert cli.main(["margins", "--edges", "1-2", "--pinned", "1", "--simulate", "--out",
                     str(late), "--delay-s", "1.5", "--t-end-s", "40"]) == 0
    assert json.loads((late / "margins.json").read_text())["simulation"]["converged"] is False
    capsys.readouterr()
    assert cli.main(["margins", "--edges", "1-2", "--pinned", "1", "--simulate", "--out",
                     str(tmp_path / "bad"), "--delay-s", "-1"]) == 2
    assert "--delay-s: expected" in capsys.readouterr().err


def test_simulate_with_the_graphical_game(tmp_path, capsys):
    """The game's gains on a graph with an agent of in-degree 2 converge; an agent that
    receives nothing has no game design: one line, exit 2, and no output folder."""
    out = tmp_path / "game"
    assert cli.main(["margins", "--edges", "1-2,1-3,2-3", "--pinned", "1", "--simulate",
                     "--design", "graphical_game", "--out", str(out), "--t-end-s", "40"]) == 0
    report = json.loads((out / "margins.json").read_text())
    assert report["simulation"]["design"] == "graphical_game"
    assert report["simulation"]["converged"] is True
    capsys.readouterr()
    bad = tmp_path / "bad"
    assert cli.main(["margins", "--edges", "1-2,3-2", "--pinned", "1", "--simulate",
                     "--design", "graphical_game", "--out", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "agent 3 receiving none" in err[0], err
    assert not bad.exists()


def test_the_graph_of_a_scenarios_cooperative_section(capsys, tmp_path):
    assert cli.main(["margins", "--scenario", "formation5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lambda_r"] == pytest.approx(1.0) and len(out["eigenvalues"]) == 4
    # a follower that also hears the leader: a second pinned agent (3 pinned, 5 hears 3)
    assert cli.main(["margins", "--scenario", "formation5", "--json", "--set",
                     "cooperative.follower=[{sysid=2,hears=[1]},{sysid=3,hears=[1]},"
                     "{sysid=4,hears=[2]},{sysid=5,hears=[3]}]", "--simulate", "--out",
                     str(tmp_path / "s"), "--design", "graphical_game"]) == 0
    report = json.loads((tmp_path / "s" / "margins.json").read_text())
    assert report["simulation"]["design"] == "graphical_game"
    assert report["simulation"]["q"] == [1.0, 1.0, 1.0, 1.0]
    capsys.readouterr()
    for argv, needle in ((["--scenario", "acda_pair"], "a [cooperative] section"),
                         (["--scenario", "formation5", "--edges", "1-2"], "found both")):
        assert cli.main(["margins", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], err


def test_simulate_replaces_its_default_output_as_its_help_says(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert cli.main(["margins", "--edges", "1-2", "--pinned", "1", "--simulate",
                         "--t-end-s", "2"]) == 0
    assert sorted(p.name for p in (tmp_path / "runs" / "margins").iterdir()) == \
        ["margins.json", "sync_errors.png"]
