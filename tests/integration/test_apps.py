"""Users' onboard apps in a real swarm: the same results in both runners, a failing step
that names its app, and a blocking one that the clock drops with its name in the reason.

The apps are `tests.helpers.apps`, loaded as ``package.module:attr`` from the working
directory (the repository's root, where the suite runs, as a user's project folder)."""

from __future__ import annotations

import json

import pytest

from comms.scenario import load_scenario
from ground.start import launch, run_inprocess

pytestmark = pytest.mark.integration
STEER = "ground.cli.app_template.steer:SteerToStrongest"


def test_a_users_app_beside_the_built_ins_gives_the_same_truth_in_both_runners(tmp_path):
    scn = load_scenario("acda_pair", (
        "run.duration_s=4", f'vehicle.2.onboard.antenna_controller="{STEER}"',
        f'vehicle.2.onboard.params."{STEER}".probe_deg=5',
        'onboard.apps=["tests.helpers.apps:Logger"]'))
    run_inprocess(scn, tmp_path / "one")
    result = launch(scn, tmp_path / "two", show_progress=False)
    assert result.exit_code == 0, result.metrics
    truth = [(tmp_path / d / "truth.csv").read_bytes() for d in ("one", "two")]
    plates = [(tmp_path / d / "plates.csv").read_bytes() for d in ("one", "two")]
    assert truth[0] == truth[1] and plates[0] == plates[1]
    resolved = (tmp_path / "two" / "scenario.toml").read_text()
    assert f"# vehicle 2 antenna_controller: {STEER} = {STEER} (swarmlink" in resolved
    logger = "tests.helpers.apps:Logger"
    assert f"# vehicle 2 app: {logger} = {logger} (tests" in resolved
    assert "# vehicle 1 antenna_controller: mpcm_pi = built-in (swarmlink" in resolved
    assert load_scenario(str(tmp_path / "two" / "scenario.toml")).vehicle(2).onboard == (
        ("antenna_controller", STEER),)  # the resolved file loads as it was
    log = (tmp_path / "two" / "logs" / "companion-2.log").read_text()
    assert "app tests.helpers.apps:Logger: UAV 2 at 0.0 s" in log  # its print, in the log


def test_an_app_whose_step_raises_fails_the_run_and_names_it(tmp_path):
    scn = load_scenario("acda_pair", ("run.duration_s=3",
                                      'vehicle.1.onboard.apps=["tests.helpers.apps:RaisesInStep"]'))
    result = launch(scn, tmp_path / "o", show_progress=False)
    assert result.exit_code == 1
    events = [json.loads(line) for line in
              (tmp_path / "o" / "events.jsonl").read_text().splitlines()]
    crashed = [e for e in events if e["kind"] == "node_crashed"]
    assert [e["node"] for e in crashed] == ["companion-1"]
    assert "app tests.helpers.apps:RaisesInStep (app): step raised ZeroDivisionError: " \
           "division by zero" in crashed[0]["error"]


def test_an_app_that_blocks_is_lost_like_a_node_with_its_name_in_the_reason(tmp_path):
    scn = load_scenario("acda_pair", ("run.duration_s=2", "run.ack_timeout_s=2.5",
                                      'vehicle.1.onboard.apps=["tests.helpers.apps:Sleepy"]'))
    result = launch(scn, tmp_path / "o", show_progress=False)
    events = [json.loads(line) for line in
              (tmp_path / "o" / "events.jsonl").read_text().splitlines()]
    lost = [e for e in events if e["kind"] == "node_lost"]
    assert [e["node"] for e in lost] == ["companion-1"], events
    assert lost[0]["reason"].startswith("no ack within 2.5 s; app tests.helpers.apps:Sleepy "
                                        "has been in its step for")
    assert result.metrics["vehicles"]["1"]["lost"] is False  # its flight controller flies on


@pytest.mark.slow  # pip, two runs and the package's own 2 x 30 s test: 21 s (make test-slow)
def test_a_package_from_the_template_installs_runs_in_both_runners_and_passes_its_test(
        tmp_path):
    """`swarmlink new-app` outside the repository, installed with pip (into a folder on
    PYTHONPATH, so the project's venv is left as it was), found by its entry-point name in
    check, in process and in a multi-process run (the nodes inherit the path), with the
    same truth both ways; then its own pytest, run from its own folder."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    swarmlink = str(Path(sys.executable).with_name("swarmlink"))
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "site")}
    subprocess.run([swarmlink, "new-app", str(tmp_path / "my-steer")], check=True,
                   capture_output=True, cwd=tmp_path)
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--target", str(tmp_path / "site"),
                    str(tmp_path / "my-steer")], check=True, capture_output=True)
    args = ["acda_pair", "--set", "onboard.antenna_controller=my_steer", "--set",
            "run.duration_s=4"]
    check = subprocess.run([swarmlink, "check", *args], capture_output=True, text=True,
                           env=env, cwd=tmp_path)
    assert check.returncode == 0, check.stderr
    run = subprocess.run([swarmlink, "run", *args, "--quiet", "--out", str(tmp_path / "two")],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    inprocess = subprocess.run(
        [sys.executable, "-c", "import sys; from pathlib import Path; "
         "from comms.scenario import load_scenario; from ground.start import run_inprocess; "
         f"run_inprocess(load_scenario('acda_pair', {tuple(args[2::2])!r}), "
         f"Path({str(tmp_path / 'one')!r}))"],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert inprocess.returncode == 0, inprocess.stderr[-2000:]
    assert (tmp_path / "one" / "truth.csv").read_bytes() == \
        (tmp_path / "two" / "truth.csv").read_bytes()
    assert "my_steer = my_steer.steer:SteerToStrongest (my_steer 0.1.0)" in \
        (tmp_path / "two" / "scenario.toml").read_text()
    own = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                         capture_output=True, text=True, env=env, cwd=tmp_path / "my-steer",
                         timeout=300)
    assert own.returncode == 0 and "1 passed" in own.stdout, own.stdout[-2000:]


def test_the_pursuit_in_the_loop_is_the_same_in_both_runners(tmp_path):
    """pursuit_pair as processes: the learned policies flown through acceleration setpoints
    over MAVLink, the drags switching in the vehicles; truth, the drags' truth and the
    capture equal the in-process run's."""
    scn = load_scenario("pursuit_pair", ("run.duration_s=30",))
    one = run_inprocess(scn, tmp_path / "one")
    result = launch(scn, tmp_path / "two", show_progress=False)
    assert result.exit_code == 0, result.metrics
    for name in ("truth.csv", "dynamics.csv"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    assert one["game"]["capture_time_s"] is not None
    assert result.metrics["game"]["capture_time_s"] == one["game"]["capture_time_s"]
