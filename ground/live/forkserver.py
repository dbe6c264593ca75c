"""A fork server for the node processes (``python -m ground.live.forkserver``).

The heavy imports (numpy, scipy, numba and its kernels, the MAVLink dialect: about a
second of CPU each) happen once, here; every node is then a fork of this process that runs
``<module>.main(argv)``, instead of a fresh interpreter importing them again.
Nothing here opens a Zenoh session (the node modules import zenoh only when a
node opens its bus, after the fork): sessions do not survive a fork, and none is
inherited.

One process, one thread (forking a threaded process is unsafe): it waits with
`selectors` on its stdin, where the launcher writes one JSON request a line,
``{"id": n, "module": ..., "argv": [...], "log": path, "node": name}`` (a pod's: its
members' names), and on a wake-up pipe that SIGCHLD writes to. A request
``{"rehearse": scenario_path}`` (no answer) records the first ticks of the run for the
nodes forked after it, which rehearse them before they join (`ground.live.rehearsal`).
It answers on stdout, one JSON line each: ``{"id": n, "pid": pid}`` once a child is
forked, ``{"pid": pid, "code": c}`` once it has exited and been reaped (``c`` as
``subprocess.Popen.returncode``: negative for the signal that ended it). At EOF on
stdin (the launcher closed it, or died) it sends SIGTERM to the children still running,
SIGKILL after 2 s, reaps them and exits; the launcher waits for it, so nothing is left
behind, not even a zombie.
"""

from __future__ import annotations

import gc
import importlib
import io
import json
import logging
import os
import pickle
import select
import selectors
import signal
import sys
import time
import traceback

TERM_GRACE_S = 2.0


def run_node(module: str, argv: list[str], log_path: str, rehearse=None) -> int:
    """A child's body: log to ``log_path``, no stdin, ``rehearse()`` if given (see
    `ground.live.rehearsal`), then ``<module>.main(argv)``'s exit code."""
    fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.dup2(null, 0)
    os.close(fd)
    os.close(null)
    # unbuffered, as PYTHONUNBUFFERED gave spawned nodes: a crash loses no line
    sys.stdout, sys.stderr = (
        io.TextIOWrapper(io.FileIO(n, "w", closefd=False), encoding="utf-8",
                         errors="backslashreplace", line_buffering=True, write_through=True)
        for n in (1, 2))
    try:
        if rehearse is not None:
            rehearse()
        code = importlib.import_module(module).main(argv)
    except SystemExit as stop:
        code = stop.code
    except BaseException:  # noqa: BLE001 - a crashed node: its traceback is its log's last lines
        traceback.print_exc()
        code = 1
    sys.stdout.flush()
    sys.stderr.flush()
    return code if isinstance(code, int) else (0 if code is None else 1)


class Server:
    def __init__(self) -> None:
        self.children: set[int] = set()
        self.rehearsal = None  # (key prefix, {node: (its NodeSpec, its recorded steps)})
        self.no_rehearsal: str | None = None  # why the recording failed, if it did
        self.out = sys.stdout.buffer
        self.wake_r, self.wake_w = os.pipe()
        os.set_blocking(self.wake_r, False)
        os.set_blocking(self.wake_w, False)
        signal.set_wakeup_fd(self.wake_w)
        signal.signal(signal.SIGCHLD, lambda *_: None)  # the wake-up fd does the work
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher decides when nodes stop

    def send(self, message: dict) -> None:
        self.out.write(json.dumps(message).encode() + b"\n")
        self.out.flush()

    def _plain_child(self) -> None:
        """In a fresh fork: none of the server's plumbing."""
        signal.set_wakeup_fd(-1)
        for sig in (signal.SIGCHLD, signal.SIGINT):
            signal.signal(sig, signal.SIG_DFL)
        for fd in (self.wake_r, self.wake_w):
            os.close(fd)

    def fork(self, request: dict) -> None:
        pid = os.fork()
        if pid == 0:
            self._plain_child()
            code = 1
            try:
                code = run_node(request["module"], request["argv"], request["log"],
                                self._rehearsal_of(request.get("node")))
            finally:
                os._exit(code)
        self.children.add(pid)
        self.send({"id": request["id"], "pid": pid})

    def _rehearsal_of(self, node: str | list[str] | None):
        """What a child forked for ``node`` (a pod: its members) rehearses first, if any."""
        if node is None:
            return None
        if self.rehearsal is None:
            why = self.no_rehearsal
            return None if why is None else lambda: print(f"rehearsal: none ({why})",
                                                          file=sys.stderr)
        from ground.live.rehearsal import rehearse

        prefix, nodes = self.rehearsal
        members = [n for n in ([node] if isinstance(node, str) else node) if n in nodes]
        if not members:  # not a participant (the Rerun recorder)
            return None

        def rehearsal() -> None:
            t0, cpu0 = time.perf_counter(), time.process_time()
            steps = sum(rehearse(nodes[n][0].build, prefix, nodes[n][1]) for n in members)
            # in the node's log, before anything of its own
            print(f"rehearsal: {steps} steps in {(time.perf_counter() - t0) * 1e3:.1f} ms "
                  f"({(time.process_time() - cpu0) * 1e3:.1f} ms of CPU)", file=sys.stderr)
        return rehearsal

    def record_rehearsal(self, scenario_path: str) -> None:
        """The first ticks of the run's scenario, recorded in a forked helper (its memory
        goes with it, not into every node's) for the nodes forked after this
        (`ground.live.rehearsal`). If that fails, one line on stderr: the nodes start cold."""
        from comms.scenario import load_scenario
        from ground.live.rehearsal import record

        try:
            scn = load_scenario(scenario_path)
        except Exception as exc:  # noqa: BLE001 - the launcher wrote it: say so, go on cold
            self._cold(f"{type(exc).__name__}: {exc}")
            return
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            self._plain_child()
            os.close(r)
            null = os.open(os.devnull, os.O_RDWR)  # not a byte on the answer pipe or the
            for fd in (0, 1, 2):                    # launcher's terminal: the result goes on w
                os.dup2(null, fd)
            try:
                logging.disable(logging.CRITICAL)
                result = ("ok", *record(scn))
            except BaseException as exc:  # noqa: BLE001 - reported by the server, in a line
                result = ("failed", f"{type(exc).__name__}: {exc}")
            with os.fdopen(w, "wb") as out:
                out.write(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
            os._exit(0)
        os.close(w)
        with os.fdopen(r, "rb") as pipe:
            data = pipe.read()
        os.waitpid(pid, 0)
        result = pickle.loads(data) if data else ("failed", "the helper died")  # noqa: S301
        if result[0] == "ok":
            from ground.run.node_specs import node_specs

            prefix, recorded = result[1], result[2]
            self.rehearsal = (prefix, {s.name: (s, recorded[s.name]) for s in node_specs(scn)
                                       if s.build is not None and s.name in recorded})
        else:
            self._cold(result[1])

    def _cold(self, why: str) -> None:
        self.no_rehearsal = why
        print(f"fork server: no rehearsal ({why}); the nodes start cold", file=sys.stderr,
              flush=True)

    def _clear_wakeups(self) -> None:
        try:
            while os.read(self.wake_r, 512):
                pass
        except BlockingIOError:
            pass

    def reap(self) -> None:
        while self.children:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            self.children.discard(pid)
            self.send({"pid": pid, "code": os.waitstatus_to_exitcode(status)})

    def drain(self) -> None:
        """At EOF: end the children still running, and reap them all."""
        for pid in self.children:
            os.kill(pid, signal.SIGTERM)
        deadline = time.monotonic() + TERM_GRACE_S
        self.reap()
        while self.children and (left := deadline - time.monotonic()) > 0:
            select.select([self.wake_r], [], [], left)  # woken by SIGCHLD
            self._clear_wakeups()
            self.reap()
        for pid in self.children:
            os.kill(pid, signal.SIGKILL)
        while self.children:
            pid, status = os.waitpid(-1, 0)
            self.children.discard(pid)
            self.send({"pid": pid, "code": os.waitstatus_to_exitcode(status)})

    def serve(self) -> None:
        sel = selectors.DefaultSelector()
        stdin = sys.stdin.buffer.raw
        sel.register(stdin, selectors.EVENT_READ, "request")
        sel.register(self.wake_r, selectors.EVENT_READ, "child")
        pending = b""
        while True:
            for key, _ in sel.select():
                if key.data == "child":
                    self._clear_wakeups()
                    self.reap()
                    continue
                chunk = os.read(stdin.fileno(), 65536)
                if not chunk:
                    self.drain()
                    return
                pending += chunk
                *lines, pending = pending.split(b"\n")
                for line in lines:
                    if line.strip():
                        request = json.loads(line)
                        if "rehearse" in request:
                            self.record_rehearsal(request["rehearse"])
                        else:
                            self.fork(request)
            self.reap()


def main(argv: list[str] | None = None) -> int:
    """``python -m ground.live.forkserver [--preload a,b]``: the node modules to import before
    forking (default `ground.run.node_specs.PRELOAD`; a run without companions has no use for
    their kernels)."""
    argv = sys.argv[1:] if argv is None else argv
    from ground.run.node_specs import PRELOAD

    preload = PRELOAD
    if argv[:1] == ["--preload"] and len(argv) == 2:
        preload = tuple(m for m in argv[1].split(",") if m)
    for module in preload:
        # a node module's compiled kernels, if it has any, are compiled (or loaded from
        # numba's cache) here, once, so that no fork compiles its own
        warm_up = getattr(importlib.import_module(module), "warm_up", None)
        if warm_up is not None:
            warm_up()
    # what the imports made lives as long as the nodes: out of the collector's sight, so a
    # node's full collection does not walk it (55-70 ms here, a late tick in realtime) and
    # does not write to those pages (which the forks then keep shared)
    gc.collect()
    gc.freeze()
    Server().serve()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
