"""A pod's logging: each member's records in a log of its own, as if it were a process.

A pod (`comms.shell.NodeShell` with members, ``[run] pack``) runs several nodes in one
process; the launcher reads each node's ``logs/<node>.log`` (the last line of a crashed
one, the app a watchdog named). The shell runs each member's code under `member_log`,
and `MemberLogs`, the pod's only logging handler, sends what is logged there to that
member's file, beside the pod's own log (`log_folder`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import threading
from pathlib import Path

_current = threading.local()  # the pod member whose code runs on this thread, if any


@contextlib.contextmanager
def member_log(name: str):
    """Log records emitted within go to member ``name``'s own log (`MemberLogs`)."""
    previous = getattr(_current, "member", None)
    _current.member = name
    try:
        yield
    finally:
        _current.member = previous


class MemberLogs(logging.Handler):
    """A pod's logging: each member's records (`member_log`) to ``<folder>/<member>.log``,
    as if it were a process of its own, the rest to the pod's own stream (stderr)."""

    def __init__(self, folder: Path | None, fmt: str) -> None:
        super().__init__()
        self.setFormatter(logging.Formatter(fmt))
        self.folder = folder
        self.own = logging.StreamHandler()
        self.own.setFormatter(self.formatter)
        self.files: dict[str, logging.Handler] = {}

    def emit(self, record: logging.LogRecord) -> None:
        member = getattr(_current, "member", None)
        if member is None:
            self.own.handle(record)
        elif self.folder is None:  # no folder: the pod's stream, the member named
            record.msg = f"[{member}] {record.msg}"
            self.own.handle(record)
        else:
            if member not in self.files:
                self.files[member] = logging.FileHandler(self.folder / f"{member}.log", "w")
                self.files[member].setFormatter(self.formatter)
            self.files[member].handle(record)

    def close(self) -> None:
        for h in (*self.files.values(), self.own):
            h.close()
        super().close()


def log_folder() -> Path | None:
    """The folder of the file this process's stderr goes to (its log), if it is a file."""
    try:
        path = Path(os.readlink(f"/proc/self/fd/{sys.stderr.fileno()}"))
    except (OSError, ValueError):
        return None
    return path.parent if path.is_file() else None
