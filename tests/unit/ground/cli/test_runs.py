"""ground.cli.runs: what the run commands make of their options before anything runs (the
scenario overrides, the output folder, the summary) and their one-line refusals."""

from __future__ import annotations

import argparse
import datetime

import pytest

from comms.scenario import builtin_names
from ground.cli import main as cli
from ground.cli import runs


def args(**kw) -> argparse.Namespace:
    base = {"scenario": "acda_pair", "set": None, "seed": None, "mode": None,
            "duration_s": None, "hosts": None, "out": None, "overwrite": False}
    return argparse.Namespace(**{**base, **kw})


def test_options_become_scenario_overrides():
    scn = runs._load(args(mode="realtime", duration_s=2.5, seed=7,
                          set=["radio.sensitivity_dbm=-90"]))
    assert (scn.run.mode, scn.run.duration_s, scn.run.seed) == ("realtime", 2.5, 7)
    assert scn.radio.sensitivity_dbm == -90
    hosted = runs._load(args(hosts="b=2", set=['bus.listen=["tcp/127.0.0.1:7447"]']))
    assert hosted.host_of("vehicle-2") == hosted.host_of("companion-2") == "b"
    assert hosted.host_of("vehicle-1") is None


def test_a_hosts_entry_without_a_name_is_refused_in_one_line(capsys):
    assert cli.main(["run", "acda_pair", "--hosts", "=2"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "swarmlink run: --hosts: expected NAME=SYSIDS such as b=17-32, found '=2'"


def test_the_default_output_folder_is_new_even_for_two_runs_in_one_second(tmp_path,
                                                                        monkeypatch):
    monkeypatch.chdir(tmp_path)

    class Frozen(datetime.datetime):  # both runs in the same second, however busy the machine
        @classmethod
        def now(cls, tz=None):
            return cls(2026, 12, 21, 1, 2, 3, tzinfo=tz)

    monkeypatch.setattr(runs.dt, "datetime", Frozen)
    first = runs._out_dir(args(), "acda_pair")
    second = runs._out_dir(args(), "acda_pair")
    assert first.parent.resolve() == second.parent.resolve() == (tmp_path / "runs").resolve()
    assert first != second and first.is_dir() and second.is_dir()
    assert first.name == "acda_pair-20261221T010203Z" and second.name == f"{first.name}-2"
    runs._point_latest(second)
    assert (second.parent / "latest").resolve() == second.resolve()
    runs._point_latest(first)  # the link moves
    assert (first.parent / "latest").resolve() == first.resolve()


def test_the_summary_has_one_row_per_vehicle_and_the_formation_lines():
    metrics = {"scenario": "s", "seed": 1, "mode": "lockstep", "ticks": 10, "sim_s": 1.0,
               "wall_s": 0.5, "real_time_factor": 2.0,
               "vehicles": {"1": {"lost": False, "distance_m": 12.34, "mean_speed_mps": 12.3,
                                  "gps_fix_ratio": 1.0},
                            "2": {"lost": True, "distance_m": 1.0, "mean_speed_mps": 1.0,
                                  "gps_fix_ratio": 0.5}},
               "telemetry": {"1": {"frames": 40}}}
    lines = runs._summary(metrics).splitlines()
    assert lines[0] == "s seed 1 lockstep: 10 ticks, 1.0 s sim in 0.50 s wall (RTF 2.0x)"
    assert lines[2].split() == ["1", "no", "12.3", "12.30", "1.000", "40"]
    assert lines[3].split() == ["2", "yes", "1.0", "1.00", "0.500", "0"]
    coop = {"design": "lqr", "leader": 1, "no_spanning_tree_s": 0.0,
            "margin_guaranteed_ratio": 0.5, "lambda_r": {"mean": 0.4, "min": 0.1},
            "followers": {"2": {"samples": 3, "mean_error_m": 1.0, "max_error_m": 2.0,
                                "final_error_m": 0.5}}}
    tail = runs._summary({**metrics, "cooperative": coop}).splitlines()[-2:]
    assert tail[0].endswith("2: 1.00/2.00/0.50") and "guaranteed 50 %" in tail[1]


def test_check_prints_the_size_and_scenarios_lists_every_builtin(capsys):
    assert cli.main(["check", "acda_pair", "--set", "run.duration_s=3"]) == 0
    assert capsys.readouterr().out.strip().endswith(": ok (2 vehicles, 30 ticks)")
    assert cli.main(["scenarios"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == list(builtin_names())


def test_batch_and_test_counts_out_of_range_are_one_line_and_exit_2(capsys, tmp_path):
    for argv, expected in (
            (["batch", "acda_pair", "--runs", "0"], "--runs: expected a whole number of at "
                                                    "least 1 and at most 100000, found 0"),
            (["batch", "acda_pair", "--runs", "1", "--jobs", "999"],
             "--jobs: expected a whole number of at least 1 and at most 256, found 999")):
        assert cli.main(argv) == 2
        assert capsys.readouterr().err.strip() == f"swarmlink batch: {expected}"
    empty = tmp_path / "none"
    empty.mkdir()
    assert cli.main(["test", str(empty)]) == 2
    assert "no scenario with [[expect]] found in" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["none"]  # nothing written


def test_check_and_run_refuse_expectations_naming_what_the_scenario_lacks(capsys, tmp_path):
    bad = ('expect=[{series = "vehicles.9.speed_mps", between_s = [0, 1], op = ">", '
           'value = 1}]')
    for argv in (["check", "acda_pair"], ["run", "acda_pair", "--out", str(tmp_path / "o")]):
        assert cli.main([*argv, "--set", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "expect[0].series: expected links.<tx>-><rx>" in err[0]
        assert err[0].endswith("found 'vehicles.9.speed_mps'")
    assert not (tmp_path / "o").exists()


def test_run_repeats_checks_warnings_before_it_starts(capsys, monkeypatch, tmp_path):
    """formation5 at dt 1 s: check warns that the sampled design diverges; run says it too
    (the launch itself is stood in for: what is asserted is what run prints first)."""
    import ground.start

    class Stop(Exception):
        pass

    def no_launch(*_args, **_kwargs):
        raise Stop

    monkeypatch.setattr(ground.start, "launch", no_launch)
    with pytest.raises(Stop):  # it got as far as the launch
        cli.main(["run", "formation5", "--set", "run.dt_s=1.0", "--set",
                  'cooperative.plant="continuous"', "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert "warning: cooperative: the design sampled at run.dt_s = 1 s is unstable" in err
