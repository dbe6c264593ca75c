"""The body of a node process: `process_start` (its log, its scenario, its bus
configuration) and `node_main` (a `comms.shell.NodeShell` on the Zenoh bus until stopped,
with a pod's members each in a log of its own)."""

from __future__ import annotations

import contextlib
import logging

from comms.member_logs import MemberLogs, log_folder, member_log
from comms.shell import NodeShell

log = logging.getLogger(__name__)

LOG_FORMAT = "%(asctime)s %(name)s %(levelname)s %(message)s"  # every node's log


def process_start(scenario_path: str, bus_json: str):
    """What every node process does first (the lockstep nodes' `node_main` and the Rerun
    recorder's): log to stderr, read the resolved scenario and the bus configuration.
    Returns (scenario, `comms.bus.BusConfig`, `comms.keys.Keys`)."""
    import sys

    from comms.bus import BusConfig
    from comms.keys import Keys
    from comms.scenario import load_scenario

    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format=LOG_FORMAT)
    scn = load_scenario(scenario_path)
    cfg = BusConfig.from_json(bus_json)
    return scn, cfg, Keys(cfg.prefix)


def node_main(scenario_path: str, bus_json: str, build, after=None, *,
              pod: str | None = None) -> int:
    """The body of every lockstep node process: `process_start`, then ``build(scenario,
    keys)`` under a `NodeShell` on the Zenoh bus until stopped (as `serve` does on any bus).

    A pod (``pod``: its name) gives ``build`` as a list of (member name, its build); each
    member is built, stepped and summed up (``after``) with its records in its own log
    (`MemberLogs`, beside the pod's).

    ``after(participant)``, if given, runs once the bus is closed (a last log line). A step
    that raised ends the process (the member, in a pod) with exit 1 and the error as the
    log's last line.
    """
    from comms.bus import ZenohBus

    scn, cfg, keys = process_start(scenario_path, bus_json)
    if pod is None:
        members = [(None, build)]
    else:
        members = list(build)
        logging.getLogger().handlers = [MemberLogs(log_folder(), LOG_FORMAT)]
    participants = []
    for name, make in members:
        with member_log(name) if name else contextlib.nullcontext():
            participants.append(make(scn, keys))
    with ZenohBus(cfg) as bus:
        shell = NodeShell(bus, keys, participants, input_timeout_s=scn.run.ack_timeout_s,
                          pod=pod)
        shell.install_signal_handlers()
        code = shell.run()
    for p in participants if after is not None else ():
        with member_log(p.name) if pod else contextlib.nullcontext():
            after(p)
    # each failure the last line of its log, where the launcher reads it
    for name, error in shell.failures.items():
        with member_log(name) if pod and name in shell.members else contextlib.nullcontext():
            log.error("%s", error)
    return code
