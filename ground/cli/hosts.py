"""The commands for other hosts and other programs: ``bridge`` (ground stations to a running
swarm), ``agent`` (run the nodes a launcher assigns), ``certs`` (mutual TLS)."""

from __future__ import annotations

import json
import logging
import sys
import threading
from pathlib import Path

from comms.shell import stopping_on_signals
from ground.cli.inputs import (
    EXIT_OK,
    BadInput,
    comma_list,
    router_reachable,
    udp_endpoint,
)


def cmd_bridge(args) -> int:
    from comms.bus import BusConfig, ZenohBus
    from comms.keys import Keys
    from ground.live.bridge import Bridge

    gcs = udp_endpoint(args.gcs)
    info = _bus_info(Path(args.run))
    router_reachable((info["router"],), f"{args.run}/bus.json: router")
    keys = Keys(info["prefix"])
    with stopping_on_signals(threading.Event(), "closing the bridge") as stop, \
            ZenohBus(BusConfig(info["prefix"], mode="client", connect=(info["router"],))) as bus:
        publishers: dict = {}

        def send(key: str, frames: bytes) -> None:
            if key not in publishers:
                publishers[key] = bus.publisher(key)
            publishers[key].put(frames)

        bridge = Bridge(keys, tuple(info["sysids"]), gcs, send, per_vehicle=args.per_vehicle)
        print(f"bridging {info['prefix']} to udp:{gcs[0]}:{gcs[1]} from 127.0.0.1 port(s) "
              + ", ".join(map(str, bridge.ports)), flush=True)
        try:
            bridge.serve(bus, stop)
        finally:
            bridge.close()
    return EXIT_OK


def _bus_info(run: Path) -> dict:
    """A running run's bus.json: its prefix, router endpoint and sysids."""
    path = run / "bus.json"
    try:
        info = json.loads(path.read_text())
    except OSError as exc:
        raise BadInput(f"{path}: expected a running run's folder with bus.json, found "
                       f"{exc.strerror}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise BadInput(f"{path}: expected the JSON written by swarmlink run, found {exc}") \
            from None
    ok = (isinstance(info, dict) and isinstance(info.get("prefix"), str)
          and isinstance(info.get("router"), str) and isinstance(info.get("sysids"), list)
          and all(isinstance(s, int) for s in info["sysids"]))
    if not ok:
        raise BadInput(f"{path}: expected keys prefix (string), router (string) and sysids "
                       f"(integers), found {json.dumps(info)[:80]}")
    return info


def cmd_agent(args) -> int:
    from comms.keys import AGENT_NAME, AGENT_NAME_RULE
    from comms.scenario.parse import ENDPOINT, is_loopback
    from ground.live.agent import serve_agent
    from ground.live.certs import CertError, check_tls

    if not AGENT_NAME.fullmatch(args.name):
        raise BadInput(f"--name: expected a name of {AGENT_NAME_RULE}, found {args.name!r}")
    if ENDPOINT.fullmatch(args.connect) is None:
        raise BadInput(f"--connect: expected a Zenoh endpoint such as tls/192.0.2.1:7447, "
                       f"found {args.connect!r}")
    for option, value, lo, hi in (("--lease-s", args.lease_s, 0.5, 3600.0),
                                  ("--join-timeout-s", args.join_timeout_s, 1.0, 1e6)):
        if not lo <= value <= hi:  # also false for nan
            raise BadInput(f"{option}: expected {lo:g}-{hi:g} s, found {value}")
    tls = None
    if args.certs is not None:
        d = Path(args.certs)
        tls = (str(d / "ca.pem"), str(d / f"{args.name}.pem"), str(d / f"{args.name}.key"))
        missing = [p for p in tls if not Path(p).is_file()]
        if missing:
            raise BadInput(f"--certs: expected {', '.join(missing)}, found no such file "
                           f"(make them with `swarmlink certs DIR --agents {args.name}`)")
        try:
            common = check_tls(*tls, where="--certs")
        except CertError as exc:
            raise BadInput(str(exc)) from None
        if common != args.name:  # the router's access control would refuse it anyway
            raise BadInput(f"--name: expected the name in {tls[1]} ({common!r}), found "
                           f"{args.name!r}")
    elif args.connect.startswith(("tls/", "quic/")):
        raise BadInput("--certs: expected the certificates for a tls/ endpoint, found none")
    elif not is_loopback(args.connect):
        print(f"swarmlink agent: warning: {args.connect} is plain text off loopback",
              file=sys.stderr)
    logging.getLogger().setLevel(logging.INFO)
    with stopping_on_signals(threading.Event(), "agent stopping", logging.WARNING) as stop:
        return serve_agent(args.connect, args.name, tls, Path(args.logs), args.join_timeout_s,
                           args.lease_s, stop)


def cmd_certs(args) -> int:
    from ground.live.certs import CertError, make_certs

    if not 1 <= args.days <= 3650:
        raise BadInput(f"--days: expected 1-3650 days, found {args.days}")
    names = comma_list("--agents", args.agents)
    hosts = comma_list("--host", args.host)
    try:
        written = make_certs(Path(args.dir), hosts, names, args.days, add=args.add)
    except CertError as exc:
        raise BadInput(str(exc)) from None
    for path in written:
        print(path)
    return EXIT_OK
