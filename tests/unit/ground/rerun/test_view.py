"""ground.rerun.view: a machine without a Vulkan driver gets one line saying what is missing
and how to install it (exit 1), before any viewer starts; the loader's search is followed."""

from __future__ import annotations

import json

import pytest
import rerun as rr

from ground.cli import main as cli
from ground.rerun import view


def test_the_drivers_the_loader_would_find(tmp_path):
    icd = tmp_path / "icd.d"
    icd.mkdir()
    (icd / "lvp_icd.x86_64.json").write_text("{}")
    assert view.vulkan_drivers({}, (str(icd), str(tmp_path / "absent"))) == [
        icd / "lvp_icd.x86_64.json"]
    # a variable that names the drivers replaces the search; one that names nothing finds none
    named = tmp_path / "mine.json"
    named.write_text("{}")
    assert view.vulkan_drivers({"VK_DRIVER_FILES": str(named)}, (str(icd),)) == [named]
    assert view.vulkan_drivers({"VK_ICD_FILENAMES": str(tmp_path / "no.json")}, (str(icd),)) == []
    assert view.vulkan_drivers({"XDG_DATA_DIRS": str(tmp_path)}, ()) == []
    (tmp_path / "vulkan").mkdir()
    (tmp_path / "vulkan" / "icd.d").symlink_to(icd, target_is_directory=True)
    assert len(view.vulkan_drivers({"XDG_DATA_DIRS": str(tmp_path)}, None)) >= 1


def recorded_run(tmp_path, ticks: int = 20):
    """A run folder with a small, valid recording (ticks 0-19 at 0.1 s) and its metrics."""
    run = tmp_path / "run"
    run.mkdir()
    rec = rr.RecordingStream("swarmlink-test")
    rec.save(str(run / "run.rrd"))
    for tick in range(ticks):
        rec.set_time("tick", sequence=tick)
        rec.log("plots/x", rr.Scalars([float(tick)]))
    rec.flush()
    rec.disconnect()
    (run / "metrics.json").write_text(json.dumps({"ticks": ticks, "sim_s": ticks * 0.1}))
    return run


def test_screenshots_without_a_vulkan_driver_say_what_to_install(tmp_path, monkeypatch, capsys):
    run = recorded_run(tmp_path)
    for var in ("VK_DRIVER_FILES", "VK_ICD_FILENAMES", "VK_ADD_DRIVER_FILES", "XDG_DATA_DIRS",
                "XDG_CONFIG_DIRS"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(view, "VULKAN_ICD_DIRS", (str(tmp_path / "no-icd"),))
    code = cli.main(["view", str(run), "--screenshot", str(tmp_path / "shots"), "--at", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and "no Vulkan driver found" in err[0], err
    assert "apt-get install mesa-vulkan-drivers" in err[0]
    assert not (tmp_path / "shots").exists()  # nothing started, nothing written


def test_a_viewer_that_dies_is_reported_by_its_error_line_not_its_last():
    import subprocess
    import sys

    said = ("[wgpu] Error: no suitable graphics adapter found (Vulkan)\n"
            "Report bugs: https://github.com/rerun-io/rerun/issues\n")
    proc = subprocess.Popen([sys.executable, "-c", f"import sys; sys.stderr.write({said!r}); "
                             "sys.exit(101)"], stderr=subprocess.PIPE)
    msg = view._failure(proc, ConnectionError("transport error"))
    assert msg.startswith("the headless Rerun viewer exited (101): [wgpu] Error: no suitable")
    assert "Report bugs" not in msg and "mesa-vulkan-drivers" in msg


def test_a_damaged_recording_is_named_as_such_at_once(tmp_path, capsys):
    run = recorded_run(tmp_path)
    whole = (run / "run.rrd").read_bytes()
    view.check_readable(run / "run.rrd")  # the whole file reads
    for damaged in (whole[: len(whole) // 2], b"not a recording" * 10):
        (run / "run.rrd").write_bytes(damaged)
        assert cli.main(["view", str(run), "--screenshot", str(tmp_path / "shots")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "not a readable recording (rerun rrd verify: " in err[0], err
    assert not (tmp_path / "shots").exists()


def test_times_past_the_end_are_clamped_with_a_warning(capsys):
    assert view.parse_times("0.5,30,99", end_s=0.9) == [0.5, 0.9]  # each frame once
    assert "--at 30, 99 s is past the recording's end (0.9 s); shown at 0.9 s" in \
        capsys.readouterr().err
    assert view.parse_times("0.5", end_s=0.9) == [0.5] and capsys.readouterr().err == ""
    for bad in ("inf", "-1", "", "a"):
        with pytest.raises(view.BadInput, match="--at: expected"):
            view.parse_times(bad, end_s=0.9)


def test_a_screenshot_folder_that_cannot_be_written_is_one_line(tmp_path, capsys):
    run = recorded_run(tmp_path)
    (tmp_path / "file").write_text("x")
    for where in (tmp_path / "file", tmp_path / "file" / "sub", "/proc/1/shots"):
        with pytest.raises(view.BadInput, match="--screenshot: expected a folder the PNGs"):
            view.screenshot_folder(str(where))
    assert view.screenshot_folder(str(tmp_path / "new" / "shots")) == tmp_path / "new" / "shots"
    assert not (tmp_path / "new").exists()  # checked, not made
    code = cli.main(["view", str(run), "--screenshot", str(tmp_path / "file" / "x"), "--at", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--screenshot: expected a folder" in err[0]
