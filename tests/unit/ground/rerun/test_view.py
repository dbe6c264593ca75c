"""ground.rerun.view: a machine without a Vulkan driver gets one line saying what is missing
and how to install it (exit 1), before any viewer starts; the loader's search is followed."""

from __future__ import annotations

import json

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


def test_screenshots_without_a_vulkan_driver_say_what_to_install(tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.rrd").write_bytes(b"RRF2")
    (run / "metrics.json").write_text(json.dumps({"ticks": 10}))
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
