"""The launcher's end of a pod (``[run] pack``): each member supervised as if it were a process.

A pod is one OS process hosting several nodes (`comms.shell.NodeShell` with members).
The launcher, its script and its tests handle nodes by name through the part of
``subprocess.Popen`` they use (`ground.live.processes.Children.procs`); a `PodMember` is
that for one member:

* its exit code is its own once it ended alone (a scripted kill: -SIGKILL; a step that
  raised: 1), else the pod process's;
* SIGKILL ends that member only, SIGSTOP freezes it only (it steps no more, so it stops
  acking and is lost after ``run.ack_timeout_s``, as a stopped process is); both are
  sent on the pod's signal key and return once the pod has confirmed them on its status
  key, so that they take effect before the next clock message, at exactly that tick;
* SIGTERM goes to the pod process (the shutdown's escalation, which ends every member).

The pod process itself, which the OS sees, is in ``Children.pods``: killing or freezing
it loses all its members, each with its own event.
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time

from comms.keys import Keys

log = logging.getLogger(__name__)

CONFIRM_S = 10.0  # a pod answers a member's signal in milliseconds; this is for a stopped one


class PodLink:
    """One pod process and what its status key said: which members ended (how) or froze."""

    def __init__(self, bus, keys: Keys, name: str, proc) -> None:
        self.name, self.proc = name, proc
        self.confirm_s = CONFIRM_S
        self.cv = threading.Condition()
        self.ended: dict[str, int] = {}
        self.frozen: set[str] = set()
        self._signal = bus.publisher(keys.pod_signal(name))
        bus.subscribe(keys.pod_status(name), self._on_status)

    def _on_status(self, _key: str, payload: bytes, _att: bytes | None) -> None:
        try:
            msg = json.loads(payload)
            ended = {str(k): int(v) for k, v in msg["ended"].items()}
            frozen = {str(n) for n in msg["frozen"]}
        except (ValueError, TypeError, KeyError, AttributeError):
            log.warning("pod %s: unreadable status %r", self.name, payload[:80])
            return
        with self.cv:
            self.ended.update(ended)
            self.frozen |= frozen
            self.cv.notify_all()

    def signal(self, member: str, what: str) -> None:
        """Kill or freeze one member; returns once the pod confirmed it (or has exited)."""
        self._signal.put(json.dumps({"node": member, "signal": what}).encode())
        done = (lambda: member in self.ended) if what == "kill" else \
            (lambda: member in self.frozen)
        deadline = time.monotonic() + self.confirm_s
        with self.cv:
            while not done() and self.proc.poll() is None:
                if time.monotonic() > deadline:  # the pod itself stopped or stuck: its
                    log.error("pod %s did not confirm %s of %s within %g s; the clock will "
                              "lose what stops acking", self.name, what, member,
                              self.confirm_s)
                    return  # members are lost by the ack timeout, as a stopped process's
                self.cv.wait(0.01)  # the pod's exit comes from another thread, unsignalled


class PodMember:
    """One node inside a pod, as the launcher handles a node process (see the module)."""

    def __init__(self, link: PodLink, name: str) -> None:
        self.link, self.name = link, name

    @property
    def pid(self) -> int:
        return self.link.proc.pid

    @property
    def returncode(self) -> int | None:
        own = self.link.ended.get(self.name)
        return own if own is not None else self.link.proc.poll()

    def poll(self) -> int | None:
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        with self.link.cv:
            while self.name not in self.link.ended:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    break
                if self.link.proc.poll() is not None:
                    break
                self.link.cv.wait(0.05 if left is None else min(0.05, left))
        code = self.returncode
        if code is None:  # as a process's wait does
            raise TimeoutError(f"{self.name} (in pod {self.link.name}) still running after "
                               f"{timeout} s")
        return code

    def send_signal(self, sig: int) -> None:
        if self.returncode is not None:
            return
        if sig == signal.SIGKILL:
            self.link.signal(self.name, "kill")
        elif sig == signal.SIGSTOP:
            self.link.signal(self.name, "freeze")
        elif sig != signal.SIGCONT:  # a frozen member stays out (it was lost); others: the pod
            self.link.proc.send_signal(sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)

    def freeze(self) -> None:
        self.send_signal(signal.SIGSTOP)
