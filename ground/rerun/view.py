"""``swarmlink view RUN_DIR``: a run's recording in the Rerun viewer, or as PNG screenshots.

* native: ``rerun RUN_DIR/run.rrd`` (the recording carries its blueprint);
* ``--web``: the web viewer served on 127.0.0.1 (never another interface), its URL
  printed;
* ``--screenshot DIR --at 10,30``: a headless viewer (``rerun --headless``, on a
  free loopback port, in its own process group so that the wrapper script and the
  real binary both stop), driven by Rerun's viewer control API
  (`rerun.experimental.ViewerClient`): open the recording, wait until the whole
  run's timelines are known, set ``sim_time``, wait until the swarm view's picture
  settles (its chunks load lazily), and save a screenshot of the window and one
  of the swarm view, per time. Rendering needs a Vulkan driver (Mesa's lavapipe is
  enough: ``make test-view`` installs it); without one, the command says so and how
  to install it (exit 1), before it starts the viewer.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from comms.bus import free_port
from ground.cli.inputs import BadInput, comma_list

LOAD_TIMEOUT_S = 120.0
#: where the Vulkan loader looks for drivers (ICD manifests) when no variable names them
#: (its defaults: /etc, XDG_CONFIG_DIRS, then XDG_DATA_DIRS, else /usr/local/share and
#: /usr/share)
VULKAN_ICD_DIRS = ("/etc/vulkan/icd.d", "/etc/xdg/vulkan/icd.d",
                   "/usr/local/share/vulkan/icd.d", "/usr/share/vulkan/icd.d")
NO_VULKAN = ("no Vulkan driver found (looked in {where}): the headless viewer renders with "
             "Vulkan; install Mesa's software driver, `apt-get install mesa-vulkan-drivers` "
             "(`make test-view` does), or point VK_DRIVER_FILES at a driver's manifest")


def vulkan_drivers(env: dict[str, str] | None = None,
                   dirs: tuple[str, ...] | None = None) -> list[Path]:
    """The Vulkan drivers' manifests the loader would find: the files VK_DRIVER_FILES (or
    the older VK_ICD_FILENAMES) and VK_ADD_DRIVER_FILES name, else the ``*.json`` in
    ``dirs`` (`VULKAN_ICD_DIRS`, with XDG_CONFIG_DIRS' and XDG_DATA_DIRS' when set)."""
    env = os.environ if env is None else env
    named = env.get("VK_DRIVER_FILES") or env.get("VK_ICD_FILENAMES")
    found = [Path(f) for v in (named, env.get("VK_ADD_DRIVER_FILES")) if v
             for f in v.split(os.pathsep) if f and Path(f).is_file()]
    if named:
        return found
    if dirs is None:
        xdg = [f"{d}/vulkan/icd.d" for var in ("XDG_CONFIG_DIRS", "XDG_DATA_DIRS")
               for d in env.get(var, "").split(os.pathsep) if d]
        dirs = (*VULKAN_ICD_DIRS, *xdg)
    return found + sorted(p for d in dirs if Path(d).is_dir() for p in Path(d).glob("*.json"))


def require_vulkan() -> None:
    """A RuntimeError saying what to install if the loader would find no Vulkan driver."""
    if not vulkan_drivers():
        raise RuntimeError(NO_VULKAN.format(where=", ".join(VULKAN_ICD_DIRS)))


def rerun_binary() -> str:
    return str(Path(sys.executable).with_name("rerun"))


VERIFY_TIMEOUT_S = 60.0  # `rerun rrd verify` reads ~3 MB/s here; past this, the viewer judges


def recording(run_dir: str) -> tuple[Path, int, float | None]:
    """The run's ``run.rrd``, its last tick and that tick's sim time (None if the run left no
    metrics), or a BadInput naming what is missing."""
    folder = Path(run_dir)
    rrd = folder / "run.rrd"
    if not rrd.is_file():
        raise BadInput(f"RUN: expected a swarmlink output folder with run.rrd, found "
                       f"{'no folder' if not folder.is_dir() else 'no run.rrd'} at {folder}")
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
        ticks, sim_s = int(metrics["ticks"]), float(metrics["sim_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return rrd, -1, None  # a run cut short: screenshots wait for whatever loads
    return rrd, ticks - 1, (ticks - 1) * sim_s / ticks if ticks > 0 else 0.0


def check_readable(rrd: Path) -> None:
    """A BadInput within seconds if ``rrd`` is not a recording Rerun can read (truncated,
    or not an .rrd at all), rather than a viewer that waits out its load timeout."""
    try:
        done = subprocess.run([rerun_binary(), "rrd", "verify", str(rrd)], capture_output=True,
                              text=True, timeout=VERIFY_TIMEOUT_S, stdin=subprocess.DEVNULL,
                              env={**os.environ, "RERUN_ANALYTICS": "0"})
    except subprocess.TimeoutExpired:
        return  # a large recording: the viewer's own load decides
    if done.returncode != 0:
        said = [ln.strip() for ln in done.stderr.splitlines() if ln.strip()]
        detail = said[0].split(": ", 1)[-1][:160] if said else f"exit {done.returncode}"
        raise BadInput(f"RUN: expected a readable recording, found {rrd}: not a readable "
                       f"recording (rerun rrd verify: {detail})")


def parse_times(text: str, end_s: float | None = None) -> list[float]:
    """``--at``'s sim times; past the recording's end (``end_s``), clamped to it with a
    warning, so that a screenshot is never labelled with a time it does not show."""
    times = comma_list("--at", text, float, "sim times in seconds such as 10,30")
    if not times or any(not (0.0 <= t < float("inf")) for t in times):
        raise BadInput(f"--at: expected one or more sim times >= 0 s, found {text!r}")
    if end_s is not None and any(t > end_s for t in times):
        late = ", ".join(f"{t:g}" for t in times if t > end_s)
        print(f"swarmlink view: warning: --at {late} s is past the recording's end "
              f"({end_s:g} s); shown at {end_s:g} s", file=sys.stderr)
        times = list(dict.fromkeys(min(t, end_s) for t in times))
    return times


def screenshot_folder(text: str) -> Path:
    """``--screenshot``'s folder, checked as a place PNGs can be written (nothing is made
    yet: `screenshots` makes it once the viewer can run), or a BadInput."""
    path = Path(text)
    ancestor = path
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    problem = None
    if path.exists() and not path.is_dir():
        problem = "a file"
    elif not ancestor.is_dir():
        problem = f"{ancestor} is a file"
    else:
        try:  # as root, os.access says yes to a read-only file system: try it
            fd, probe = tempfile.mkstemp(dir=ancestor, prefix=".swarmlink-write-test")
            os.close(fd)
            os.unlink(probe)
        except OSError as exc:
            problem = exc.strerror or str(exc)
    if problem is not None:
        raise BadInput(f"--screenshot: expected a folder the PNGs can be written to, found "
                       f"{text}: {problem}")
    return path


def open_viewer(rrd: Path, web: bool) -> int:
    """The native viewer (or the web viewer on loopback); returns when it is closed."""
    cmd = [rerun_binary(), str(rrd)]
    if web:
        http, grpc = free_port(), free_port()
        cmd += ["--web-viewer", "--bind", "127.0.0.1", "--web-viewer-port", str(http),
                "--port", str(grpc)]
        print(f"web viewer: http://127.0.0.1:{http}?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A"
              f"{grpc}%2Fproxy", flush=True)
    return subprocess.call(cmd, env={**os.environ, "RERUN_ANALYTICS": "0"})


def screenshots(rrd: Path, last_tick: int, out_dir: Path, times: list[float],
                size: str = "1600x900") -> list[Path]:
    """PNGs of the whole window and of the swarm view at each sim time; their paths."""
    from rerun.experimental import ViewerClient

    require_vulkan()
    out_dir.mkdir(parents=True, exist_ok=True)
    port = free_port()
    viewer = subprocess.Popen(
        [rerun_binary(), "--headless", "--bind", "127.0.0.1", "--port", str(port),
         "--window-size", size, str(rrd.resolve())], env={**os.environ, "RERUN_ANALYTICS": "0"},
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        start_new_session=True)
    written = []
    try:
        try:
            client = _connect(ViewerClient, f"rerun+http://127.0.0.1:{port}/proxy", viewer)
            state = _wait_loaded(client, last_tick)
        except (ConnectionError, OSError, TimeoutError) as exc:  # the viewer went away
            raise RuntimeError(_failure(viewer, exc)) from None
        swarm = next((v.view_id for v in state.views if "3D" in v.view_class), None)
        for t in times:
            client.set_time("sim_time", duration=t, play_state="paused")
            stem = f"{rrd.parent.name}_{t:g}s"
            settled = _settled(client, swarm)  # the viewer streams chunks in as it paints
            if swarm is not None:
                (out_dir / f"{stem}_swarm.png").write_bytes(settled)
            (out_dir / f"{stem}.png").write_bytes(client.take_screenshot())
            written += [out_dir / f"{stem}.png"] + \
                ([out_dir / f"{stem}_swarm.png"] if swarm is not None else [])
    finally:
        try:
            os.killpg(viewer.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        viewer.wait(timeout=10)
    return written


def _connect(client_cls, url: str, viewer: subprocess.Popen):
    deadline = time.monotonic() + 30.0
    while True:
        try:
            client = client_cls(url)
            client.get_state()
            return client
        except Exception as exc:  # noqa: BLE001 - the viewer is still starting
            if viewer.poll() is not None:
                raise RuntimeError(_failure(viewer, exc)) from None
            if time.monotonic() > deadline:
                raise RuntimeError(f"the headless Rerun viewer did not answer: {exc}") from None
            time.sleep(0.2)  # it opens its port within a second; there is no event to wait on


def _failure(viewer: subprocess.Popen, exc: Exception) -> str:
    """What the viewer said when it failed: the line of its stderr that names the error
    (its last line is an invitation to report bugs), and the Vulkan hint if that is it."""
    try:
        viewer.wait(timeout=5)
        lines = viewer.stderr.read().decode(errors="replace").strip().splitlines()
    except (subprocess.TimeoutExpired, OSError, ValueError):
        lines = []
    lines = [ln.strip() for ln in lines if ln.strip() and "report bugs" not in ln.lower()]
    said = next((ln for ln in lines if any(w in ln.lower() for w in ("panicked", "error"))),
                lines[-1] if lines else f"{type(exc).__name__}: {exc}")
    if any(w in " ".join(lines).lower() for w in ("vulkan", "adapter", "wgpu")):
        said += "; " + NO_VULKAN.split(": ", 1)[1]
    code = viewer.returncode
    return "the headless Rerun viewer " + ("failed" if code is None else f"exited ({code})") \
        + f": {said}"


def _settled(client, view_id, repeats: int = 3, tries: int = 60) -> bytes:
    """A screenshot of ``view_id`` once ``repeats`` paints in a row are identical: the file's
    chunks load lazily, and the control API says nothing of that, so the picture is the
    signal. Each call waits for a paint; no clock involved."""
    last, same = None, 0
    for _ in range(tries):
        png = client.take_screenshot(view_id)
        same = same + 1 if png == last else 0
        if same + 1 >= repeats:
            return png
        last = png
    raise RuntimeError(f"the view kept changing over {tries} paints")


def _wait_loaded(client, last_tick: int):
    """Until the active recording's tick timeline reaches ``last_tick`` and nothing loads."""
    deadline = time.monotonic() + LOAD_TIMEOUT_S
    while True:
        state = client.get_state()
        ends = [tl.end for rec in state.recordings for tl in rec.timelines if tl.name == "tick"]
        if ends and max(ends) >= last_tick and not state.loading:
            return state
        if time.monotonic() > deadline:
            raise RuntimeError(f"the recording did not load within {LOAD_TIMEOUT_S:g} s "
                               f"(tick {max(ends, default=-1)} of {last_tick})")
        time.sleep(0.2)  # the viewer streams the file in; polling its state is the API
