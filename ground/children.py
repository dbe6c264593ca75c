"""The launcher's child processes: spawned as ``python -m <module>``, supervised, shut down.

Each node runs in its own OS process (spawn, never fork: Zenoh sessions do not
survive a fork) with its log in ``logs/<node>.log``. `Children.shutdown` waits
for a clean exit, then sends SIGTERM, then SIGKILL, within 5 s (a named child
may be given longer first: the Rerun recorder draining its queue).
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from comms.bus import BusConfig
from ground.nodes import NodeSpec

log = logging.getLogger(__name__)

SHUTDOWN_GRACE_S = 1.5  # after the stop message, before SIGTERM
TERM_GRACE_S = 2.5  # after SIGTERM, before SIGKILL (total stays under 5 s)


class Children:
    """The spawned node processes, by node name."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        self._files: list[Any] = []

    def spawn(self, spec: NodeSpec, scenario_path: Path, bus: BusConfig) -> None:
        out = (self.log_dir / f"{spec.name}.log").open("wb")
        self._files.append(out)
        cmd = [sys.executable, "-m", spec.module, "--scenario", str(scenario_path),
               *spec.args, *bus.to_args()]
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs[spec.name] = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT,
                                                 stdin=subprocess.DEVNULL, env=env)

    def is_dead(self, name: str) -> bool:
        proc = self.procs.get(name)
        return proc is not None and proc.poll() is not None

    def first_failure(self) -> str | None:
        for name, proc in sorted(self.procs.items()):
            if proc.poll() is not None:
                return name
        return None

    def log_tail(self, name: str, lines: int = 15) -> str:
        path = self.log_dir / f"{name}.log"
        try:
            return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def last_line(self, name: str) -> str:
        """The last non-empty line of a node's log (a crashed node's exception)."""
        lines = [ln for ln in self.log_tail(name, 40).splitlines() if ln.strip()]
        return lines[-1].strip() if lines else "(empty log)"

    def shutdown(self, grace_s: float = SHUTDOWN_GRACE_S,
                 patient: dict[str, float] | None = None) -> dict[str, int]:
        """Wait for a clean exit, then SIGTERM, then SIGKILL; returns the exit codes.

        A child named in ``patient`` is given that many seconds to exit by itself first.
        """
        for name, wait_s in (patient or {}).items():
            if name in self.procs:
                _wait(self.procs[name], time.monotonic() + wait_s)
        deadline = time.monotonic() + grace_s
        for proc in self.procs.values():
            _wait(proc, deadline)
        alive = [p for p in self.procs.values() if p.poll() is None]
        for proc in alive:
            proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + TERM_GRACE_S
        for proc in alive:
            _wait(proc, deadline)
        for proc in self.procs.values():
            if proc.poll() is None:
                log.warning("pid %d did not stop: SIGKILL", proc.pid)
                proc.kill()
                proc.wait()
        for f in self._files:
            f.close()
        self._files.clear()
        return {name: p.returncode for name, p in self.procs.items()}


def wait_stopped(pid: int, timeout_s: float = 2.0) -> None:
    """Until the kernel reports the process stopped (state T in /proc/<pid>/stat)."""
    stat = Path(f"/proc/{pid}/stat")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            state = stat.read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            return  # gone, or no procfs: nothing better to wait on
        if state in ("T", "t"):
            return
        time.sleep(0.001)  # a stop takes microseconds; there is no event to wait on


def _wait(proc: subprocess.Popen, deadline: float) -> None:
    try:
        proc.wait(timeout=max(0.0, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        pass
