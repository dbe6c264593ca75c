"""The launcher's child processes: forked from ``ground.live.forkserver``, supervised, shut down.

Each node runs in its own OS process with its log in ``logs/<node>.log``. The
heavy imports happen once per run, in the fork server, which forks every node
before it opens its Zenoh session (see that module). Children are ordinary OS
processes: their pid can be signalled, stopped and killed, and the server reports
each one's exit code as ``Popen`` would (negative: the signal that ended it).

`Children.shutdown` waits for a clean exit, then sends SIGTERM, then SIGKILL,
within 5 s (a named child may be given longer first: the Rerun recorder
draining its queue), then closes the fork server and waits for it.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from comms.bus import BusConfig
from ground.live.pods import PodLink, PodMember
from ground.run.node_specs import NodeSpec

log = logging.getLogger(__name__)

SHUTDOWN_GRACE_S = 1.5  # after the stop message, before SIGTERM
TERM_GRACE_S = 2.5  # after SIGTERM, before SIGKILL (total stays under 5 s)


class ForkServer:
    """The launcher's end of ``ground.live.forkserver``: spawn requests out, pids and exits in."""

    def __init__(self, preload: tuple[str, ...] | None = None) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # the node modules it imports before forking (None: all of `forkserver.PRELOAD`)
        modules = ["--preload", ",".join(preload)] if preload is not None else []
        self.proc = subprocess.Popen([sys.executable, "-m", "ground.live.forkserver", *modules],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=None, env=env)
        self._cv = threading.Condition()
        self._pids: dict[int, int] = {}  # request id -> pid
        self.codes: dict[int, int] = {}  # pid -> exit code
        self._closed = False
        self._next = 0
        self._reader = threading.Thread(target=self._read, name="forkserver", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        try:
            for line in self.proc.stdout:
                msg = json.loads(line)
                with self._cv:
                    if "code" in msg:
                        self.codes[msg["pid"]] = msg["code"]
                    else:
                        self._pids[msg["id"]] = msg["pid"]
                    self._cv.notify_all()
        except Exception:  # a garbled answer: nothing more can be trusted, say so loudly
            log.exception("fork server: unreadable answer")
        finally:  # a waiting spawn or wait_exit must not hang on a reader that is gone
            with self._cv:
                self._closed = True
                self._cv.notify_all()

    def _request(self, request: dict) -> None:
        self.proc.stdin.write(json.dumps(request).encode() + b"\n")
        self.proc.stdin.flush()

    def rehearse(self, scenario_path: Path) -> None:
        """Have the server record the run's first ticks, which every node forked after this
        steps through before it joins (`ground.live.rehearsal`)."""
        self._request({"rehearse": str(scenario_path)})

    def spawn(self, module: str, argv: list[str], log_path: Path,
              node: str | list[str] | None = None) -> int:
        """Fork a node; its pid (the server has the imports done before it answers)."""
        with self._cv:
            rid, self._next = self._next, self._next + 1
        self._request({"id": rid, "module": module, "argv": argv, "log": str(log_path),
                       "node": node})
        with self._cv:
            self._cv.wait_for(lambda: rid in self._pids or self._closed)
            if rid not in self._pids:
                raise RuntimeError(f"the fork server exited (code {self.proc.poll()}) before "
                                   f"it started {module}")
            return self._pids[rid]

    def wait_exit(self, pid: int, timeout: float | None) -> int | None:
        with self._cv:
            self._cv.wait_for(lambda: pid in self.codes or self._closed, timeout)
            return self.codes.get(pid)

    def close(self) -> None:
        """EOF to the server: it ends what still runs, reaps it all and exits; wait for it."""
        if self.proc.stdin and not self.proc.stdin.closed:
            self.proc.stdin.close()
        self.proc.wait()
        self._reader.join()


class NodeProcess:
    """One forked node, with the part of ``subprocess.Popen`` the launcher and tests use."""

    def __init__(self, server: ForkServer, pid: int) -> None:
        self._server = server
        self.pid = pid

    @property
    def returncode(self) -> int | None:
        return self._server.codes.get(self.pid)

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        code = self._server.wait_exit(self.pid, timeout)
        if code is None:
            raise TimeoutError(f"pid {self.pid} still running after {timeout} s")
        return code

    def send_signal(self, sig: int) -> None:
        if self.returncode is None:  # an exited node's pid may be another process's now
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # exited and reaped, its exit code not yet told:
                pass  # nothing left to signal (a teardown raced it once in make test)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


#: "fork": nodes forked from the fork server; "spawn": one fresh interpreter per node (as
#: before the fork server; bench_fullstack's start-up baseline)
START_METHOD = "fork"


class Children:
    """The node processes, by node name, forked from one fork server per run."""

    def __init__(self, log_dir: Path, preload: tuple[str, ...] | None = None) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, NodeProcess | subprocess.Popen | PodMember] = {}
        self.pods: dict[str, NodeProcess | subprocess.Popen] = {}  # pod -> its process
        self.bus, self.keys = None, None  # a pod's members are signalled over the run's bus
        # the server starts importing now, while the launcher sets up
        self.server = ForkServer(preload) if START_METHOD == "fork" else None
        self._files: list = []
        self._remote_tails: dict[str, dict[str, str]] = {}  # node -> its agent's tails

    def adopt(self, spec: NodeSpec, proc, tails: dict[str, str]) -> None:
        """A node another host runs (`ground.live.agent.RemoteNode`): supervised like a child;
        its log stays on that host and ``tails`` holds what the agent sent of it."""
        self._add(spec, proc)
        for name in (spec.name, *spec.members):
            self._remote_tails[name] = tails

    def _add(self, spec: NodeSpec, proc) -> None:
        if not spec.members:
            self.procs[spec.name] = proc
            return
        self.pods[spec.name] = proc  # each member as a process of its own (`ground.live.pods`)
        link = PodLink(self.bus, self.keys, spec.name, proc)
        for name in spec.members:
            self.procs[name] = PodMember(link, name)

    def processes(self) -> list:
        """Every OS process (a pod once), as the OS sees them."""
        return [*self.pods.values(),
                *(p for p in self.procs.values() if not isinstance(p, PodMember))]

    def spawn(self, spec: NodeSpec, scenario_path: Path, bus: BusConfig) -> None:
        argv = ["--scenario", str(scenario_path), *spec.args, *bus.to_args()]
        log_path = self.log_dir / f"{spec.name}.log"
        if self.server is not None:
            self._add(spec, NodeProcess(self.server, self.server.spawn(
                spec.module, argv, log_path, list(spec.members) or spec.name)))
            return
        out = log_path.open("wb")
        self._files.append(out)
        self._add(spec, subprocess.Popen(
            [sys.executable, "-m", spec.module, *argv], stdout=out, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, env=dict(os.environ, PYTHONUNBUFFERED="1")))

    def rehearse(self, scenario_path: Path) -> None:
        """The nodes forked from now on rehearse the run's first ticks before they join."""
        if self.server is not None:
            self.server.rehearse(scenario_path)

    def freeze(self, name: str) -> None:
        """SIGSTOP a node and return once it is stopped (signals land asynchronously); a
        node on another host is stopped and confirmed by its agent."""
        proc = self.procs[name]
        if hasattr(proc, "freeze"):
            proc.freeze()
            return
        proc.send_signal(signal.SIGSTOP)
        wait_stopped(proc.pid)

    def is_dead(self, name: str) -> bool:
        proc = self.procs.get(name)
        return proc is not None and proc.poll() is not None

    def first_failure(self) -> str | None:
        for name, proc in sorted(self.procs.items()):
            if proc.poll() is not None:
                return name
        return None

    def log_tail(self, name: str, lines: int = 15) -> str:
        if name in self._remote_tails:  # a member of a remote pod: the pod's
            tails = self._remote_tails[name]
            pod = getattr(self.procs.get(name), "link", None)
            text = tails.get(name) or (tails.get(pod.name, "") if pod is not None else "")
            return "\n".join(text.splitlines()[-lines:])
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
        for proc in self.processes():
            _wait(proc, deadline)
        alive = [p for p in self.processes() if p.poll() is None]
        for proc in alive:
            proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + TERM_GRACE_S
        for proc in alive:
            _wait(proc, deadline)
        for proc in self.processes():
            if proc.poll() is None:
                log.warning("pid %d did not stop: SIGKILL", proc.pid)
                proc.kill()
                proc.wait()
        if self.server is not None:
            self.server.close()
        for f in self._files:
            f.close()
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


def _wait(proc: NodeProcess | subprocess.Popen, deadline: float) -> None:
    try:
        proc.wait(timeout=max(0.0, deadline - time.monotonic()))
    except (TimeoutError, subprocess.TimeoutExpired):
        pass
