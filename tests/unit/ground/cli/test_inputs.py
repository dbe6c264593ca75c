"""Every bad input gets exit 2 and one line naming what was expected and found; nothing is
made or spawned. Each case is a reproduction from the house-in-order issue."""

from __future__ import annotations

import json
import os
import socket

import pytest

from ground.cli import main as cli
from ground.cli.inputs import BadInput, output_folder


def run_cli(capsys, *argv: str) -> tuple[int, list[str]]:
    code = cli.main(list(argv))
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return code, err


def assert_one_line(code: int, err: list[str], *needles: str) -> None:
    assert code == 2, err
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    for needle in needles:
        assert needle in err[0], err[0]


@pytest.fixture
def bad_files(tmp_path):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(128, 256)))
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # reading it would block for ever
    return {"binary": binary, "directory": folder, "fifo": fifo}


@pytest.mark.parametrize("kind,expected", [("binary", "expected UTF-8 text"),
                                           ("directory", "found a directory"),
                                           ("fifo", "found a FIFO")])
def test_a_scenario_that_is_no_text_file_is_refused(capsys, bad_files, kind, expected):
    assert_one_line(*run_cli(capsys, "check", str(bad_files[kind])), expected)


def test_a_vehicle_override_into_a_file_whose_vehicle_is_no_array_of_tables(capsys, tmp_path):
    path = tmp_path / "flat.toml"
    path.write_text('vehicle = 3\n[run]\nname = "flat"\n')
    code, err = run_cli(capsys, "check", str(path), "--set", "vehicle.1.start.x_m=1")
    assert code == 2 and "Traceback" not in "".join(err)
    assert any("vehicle.1.start.x_m: expected the file's vehicle to be an array of tables"
               in line for line in err), err


@pytest.mark.parametrize("override,needle", [
    ("vehicle.1.start.x_m=1e300", "vehicle[0].start.x_m: expected a number <= 100000"),
    ("vehicle.1.mobility.speed_max_mps=1e300", "speed_max_mps: expected a number <= 100"),
    ("run.ack_timeout_s=1e-9", "run.ack_timeout_s: expected a number >= 0.5"),
    ("run.dt_s=1e-9", "run.dt_s: expected a number >= 0.001"),
    ("run.duration_s=1e12", "run.duration_s: expected a number <= 1e+07"),
    ("bus.zenoh_connect=['foo/bar']", "bus.zenoh_connect[0]: expected a Zenoh endpoint"),
])
def test_absurd_values_are_refused_by_check_and_by_run(capsys, tmp_path, override, needle):
    for argv in (("check", "swarm_small"), ("run", "swarm_small", "--out", str(tmp_path / "o"))):
        assert_one_line(*run_cli(capsys, *argv, "--set", override), needle)
    assert not (tmp_path / "o").exists()  # nothing made


def out_cases(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    return [(str(a_file), "found a file"),
            (str(a_file / "under"), "Not a directory"),
            ("/proc/swarmlink-run", "expected a folder it can write"),
            (str(tmp_path / ("n" * 300)), "at most 255 bytes"),
            ("", "found an empty string")]


def test_unusable_output_folders_are_refused_before_anything_runs(capsys, tmp_path):
    for out, needle in out_cases(tmp_path):
        assert_one_line(*run_cli(capsys, "run", "swarm_small", "--out", out), "--out", needle)


def test_a_non_empty_output_folder_is_refused_without_overwrite(capsys, tmp_path):
    out = tmp_path / "previous"
    out.mkdir()
    (out / "scenario.toml").write_text("")
    assert_one_line(*run_cli(capsys, "run", "swarm_small", "--out", str(out)),
                    "pass --overwrite")


def test_overwrite_clears_a_previous_output_and_nothing_else(tmp_path):
    previous = tmp_path / "previous"
    (previous / "logs").mkdir(parents=True)
    (previous / "metrics.json").write_text("{}")
    (previous / "logs" / "vehicle-9.log").write_text("stale")
    assert output_folder(str(previous), overwrite=True) == previous
    assert list(previous.iterdir()) == []  # stale files of the first run are gone
    other = tmp_path / "other"
    other.mkdir()
    (other / "thesis.tex").write_text("keep me")
    with pytest.raises(BadInput, match="clears only a previous swarmlink output"):
        output_folder(str(other), overwrite=True)
    assert (other / "thesis.tex").read_text() == "keep me"


@pytest.mark.parametrize("gcs,needle", [
    ("udp:127.0.0.1:99999", "expected a port in 1-65535, found 99999"),
    ("udp:nosuchhost.invalid:14550", "expected a host that resolves"),
    ("tcp:127.0.0.1:14550", "expected udp:HOST:PORT"),
])
def test_bad_ground_station_endpoints_are_refused(capsys, tmp_path, gcs, needle):
    assert_one_line(*run_cli(capsys, "run", "swarm_small", "--gcs", gcs,
                             "--out", str(tmp_path / "o")), needle)
    assert not (tmp_path / "o").exists()


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed again when the block ends: nothing listens


def test_an_unreachable_router_is_refused_before_spawn(capsys, tmp_path):
    code, err = run_cli(capsys, "run", "swarm_small", "--out", str(tmp_path / "o"), "--set",
                        f"bus.zenoh_connect=['tcp/127.0.0.1:{closed_port()}']")
    assert_one_line(code, err, "bus.zenoh_connect[0]: expected a reachable Zenoh router")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv,needle", [
    (("batch", "swarm_small", "--runs", "0"), "--runs: expected a whole number of at least 1"),
    (("batch", "swarm_small", "--runs", "2", "--jobs", "0"), "--jobs"),
    (("airspace", "--vehicles", "a"), "--vehicles: expected a comma-separated list"),
    (("airspace", "--steps", "0"), "--steps: expected a whole number in 1-"),
    (("airspace", "--box-m", "nan"), "--box-m: expected a number in [1e-6, 1e6]"),
])
def test_bad_counts_of_batch_and_airspace_are_refused(capsys, argv, needle):
    assert_one_line(*run_cli(capsys, *argv), needle)


def test_bridge_on_a_folder_without_a_running_run_is_refused(capsys, tmp_path):
    assert_one_line(*run_cli(capsys, "bridge", str(tmp_path), "--gcs", "udp:127.0.0.1:14550"),
                    "bus.json")
    (tmp_path / "bus.json").write_text("{not json")
    assert_one_line(*run_cli(capsys, "bridge", str(tmp_path), "--gcs", "udp:127.0.0.1:14550"),
                    "expected the JSON written by swarmlink run")
    (tmp_path / "bus.json").write_text(json.dumps({"prefix": 3}))
    assert_one_line(*run_cli(capsys, "bridge", str(tmp_path), "--gcs", "udp:127.0.0.1:14550"),
                    "expected keys prefix")
    finished = {"prefix": "swarmlink/x", "router": f"tcp/127.0.0.1:{closed_port()}",
                "sysids": [1]}
    (tmp_path / "bus.json").write_text(json.dumps(finished))
    assert_one_line(*run_cli(capsys, "bridge", str(tmp_path), "--gcs", "udp:127.0.0.1:14550"),
                    "expected a reachable Zenoh router")


def test_at_most_twenty_scenario_errors_are_printed_then_a_count(capsys, tmp_path):
    path = tmp_path / "many.toml"
    path.write_text('[run]\nname = "many"\n' + "".join(
        f'[[vehicle]]\nsysid = {i}\nstart = {{ x_m = 1e9 }}\n' for i in range(1, 31)))
    code, err = run_cli(capsys, "check", str(path))
    assert code == 2 and len(err) == 21
    assert err[-1] == "and 10 more"


def test_view_of_a_folder_without_a_recording_is_one_line_and_exit_2(tmp_path, capsys):
    assert cli.main(["view", str(tmp_path), "--screenshot", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "expected a swarmlink output folder with run.rrd" in err[0]
    assert not (tmp_path / "s").exists()
    assert cli.main(["view", str(tmp_path / "missing")]) == 2
    assert cli.main(["view", str(tmp_path), "--screenshot", "x", "--at", "ten"]) == 2


def test_a_bad_companion_implementation_in_the_environment_is_one_line(capsys, monkeypatch,
                                                                        tmp_path):
    monkeypatch.setenv("SWARMLINK_COMPANION", "fast")
    code, err = run_cli(capsys, "run", "acda_pair", "--out", str(tmp_path / "out"))
    assert_one_line(code, err, "SWARMLINK_COMPANION", "batched, reference", "'fast'")
    assert not (tmp_path / "out").exists()  # nothing made
    monkeypatch.setenv("SWARMLINK_COMPANION", "reference")
    assert cli.main(["check", "acda_pair"]) == 0
