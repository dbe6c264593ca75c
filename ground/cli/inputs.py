"""Checks of the command line's inputs, made before anything is spawned.

Each raises `BadInput` with one line, ``what: expected ..., found ...``; the
CLI prints it and exits 2. Nothing here leaves a process or a half-made run
behind: an output folder is made (or cleared, with ``overwrite``) only once it
is known to be usable.
"""

from __future__ import annotations

import errno
import os
import shutil
import socket
from pathlib import Path

from comms.scenario import Scenario
from comms.scenario.parse import ENDPOINT, is_loopback
from ground import GroundError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2  # the CLI's exit codes (docs/interfaces.md)
NAME_MAX = 255  # bytes in one path component (Linux)
PATH_MAX = 4096
#: files whose presence marks a folder as swarmlink output, which --overwrite may clear
OUTPUT_MARKERS = ("scenario.toml", "metrics.json", "batch.json", "airspace.json", "junit.xml",
                  "margins.json")
CONNECT_CHECK_S = 2.0


class BadInput(GroundError):
    """An input the user must change; the CLI exits 2 with this one line."""


def comma_list(option: str, text: str | None, kind=str, expected: str = "names") -> list:
    """The items of a comma-separated option, each stripped (empty ones dropped) and
    converted by ``kind``; a BadInput naming the option, what it expects and what it found
    (the one home of the command line's list parsing)."""
    items = [v.strip() for v in (text or "").split(",") if v.strip()]
    try:
        return [kind(v) for v in items]
    except ValueError:
        raise BadInput(f"{option}: expected a comma-separated list of {expected}, found "
                       f"{text!r}") from None


def _oserror(exc: OSError) -> str:
    return exc.strerror or errno.errorcode.get(exc.errno or 0, str(exc))


def path_name(option: str, text: str) -> Path:
    """``text`` as a path the system can look up: at most 4096 bytes, each name at most
    255 (past them every lookup is ENAMETOOLONG, an OSError from ``exists`` itself)."""
    try:
        encoded = os.fsencode(text)
    except UnicodeError:
        raise BadInput(f"{option}: expected a path, found characters that are not "
                       f"file-name text in {text[:40]!r}") from None
    if len(encoded) > PATH_MAX or b"\x00" in encoded:
        raise BadInput(f"{option}: expected a path of at most {PATH_MAX} bytes without NUL, "
                       f"found {len(encoded)} bytes")
    path = Path(text)
    for part in path.parts:
        if len(os.fsencode(part)) > NAME_MAX:
            raise BadInput(f"{option}: expected names of at most {NAME_MAX} bytes in the path, "
                           f"found one of {len(os.fsencode(part))} bytes ({part[:20]}...)")
    return path


def output_folder(text: str, overwrite: bool = False, option: str = "--out") -> Path:
    """A usable, empty output folder at ``text``, made now.

    Refuses an empty name, a component over 255 bytes, a path under a file, a
    file, an unwritable place, and a non-empty folder unless ``overwrite``
    (which clears it, but only if it holds a previous swarmlink output).
    """
    if not text.strip():
        raise BadInput(f"{option}: expected a folder path, found an empty string")
    path = path_name(option, text)
    if path.exists() and not path.is_dir():
        raise BadInput(f"{option}: expected a folder, found a file at {path}")
    if path.is_dir() and any(path.iterdir()):
        if not overwrite:
            raise BadInput(f"{option}: expected an empty or new folder, found {path} with files "
                           "in it (pass --overwrite to replace a previous run's output)")
        if not any((path / m).exists() for m in OUTPUT_MARKERS):
            raise BadInput(f"{option}: --overwrite clears only a previous swarmlink output "
                           f"(with one of {', '.join(OUTPUT_MARKERS)}), found {path} without")
        _clear(path, option)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".swarmlink-write-check"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise BadInput(f"{option}: expected a folder it can write, found {path}: "
                       f"{_oserror(exc)}") from None
    return path


def _clear(path: Path, option: str) -> None:
    try:
        for child in path.iterdir():
            if child.is_dir() and not child.is_symlink():
                shutil.rmtree(child)
            else:
                child.unlink()
    except OSError as exc:
        raise BadInput(f"{option}: expected a folder it can clear, found {path}: "
                       f"{_oserror(exc)}") from None


def udp_endpoint(text: str, option: str = "--gcs") -> tuple[str, int]:
    """``udp:HOST:PORT`` -> (IPv4 address, port), the host resolved once, here."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] != "udp" or not parts[1] or not parts[2].isdigit():
        raise BadInput(f"{option}: expected udp:HOST:PORT, found {text!r}")
    port = int(parts[2])
    if not 1 <= port <= 65535:
        raise BadInput(f"{option}: expected a port in 1-65535, found {port}")
    try:
        infos = socket.getaddrinfo(parts[1], port, socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise BadInput(f"{option}: expected a host that resolves to an IPv4 address, found "
                       f"{parts[1]!r} ({exc})") from None
    return infos[0][4][0], port


def router_reachable(endpoints: tuple[str, ...], what: str = "bus.zenoh_connect") -> None:
    """Every TCP/TLS endpoint accepts a connection (a router listens there), checked once.

    UDP and QUIC endpoints cannot be probed without speaking Zenoh and are left to it.
    """
    for i, text in enumerate(endpoints):
        m = ENDPOINT.fullmatch(text)
        if m is None:
            raise BadInput(f"{what}[{i}]: expected PROTOCOL/HOST:PORT, found {text!r}")
        if m.group(1) not in ("tcp", "tls"):
            continue
        host = m.group(2).strip("[]")
        try:
            with socket.create_connection((host, int(m.group(3))), timeout=CONNECT_CHECK_S):
                pass
        except OSError as exc:
            reason = "no answer" if isinstance(exc, TimeoutError) else _oserror(exc)
            raise BadInput(f"{what}[{i}]: expected a reachable Zenoh router, found {text} "
                           f"unreachable ({reason})") from None


HOST_STALL_S = 15.0  # an ack timeout and a lease that outlast Zenoh's ~10 s stall on a host loss


def scenario_warnings(scn: Scenario) -> list[str]:
    """What `swarmlink check` warns about in a valid scenario: plain text off loopback, an
    ack timeout or lease too short for a host loss with [hosts], and a [cooperative]
    design that is unstable at the scenario's step."""
    out = []
    for key, value in (("run.ack_timeout_s", scn.run.ack_timeout_s),
                       ("bus.lease_s", scn.bus.lease_s)):
        if scn.hosts and value < HOST_STALL_S:
            out.append(f"{key} = {value:g} s: a host that drops off silently stalls the Zenoh "
                       f"router for about 10 s (eclipse-zenoh/zenoh#2718), and every node "
                       f"would be lost with it; use >= {HOST_STALL_S:g} s with [hosts]")
    if scn.cooperative.enabled:
        from controllers.formation import designed_graph, loop_margins

        radius = loop_margins(scn.cooperative, designed_graph(scn.cooperative),
                              scn.run.dt_s).radius
        if radius >= 1.0:
            fix = 'use cooperative.plant = "sampled", lower run.dt_s or the weights' \
                if scn.cooperative.plant == "continuous" else "lower run.dt_s or the weights"
            out.append(f"cooperative: the design sampled at run.dt_s = {scn.run.dt_s:g} s is "
                       f"unstable (spectral radius {radius:.3g} >= 1): the formation will "
                       f"diverge; {fix}")
    plain = [e for e in scn.bus.listen
             if not is_loopback(e) and not e.startswith(("tls/", "quic/"))]
    if plain:
        out.append(f"bus.insecure: {', '.join(plain)} carries the swarm in plain text: anyone "
                   "on that network can read and inject it (use tls/ and [bus] tls)")
    return out
