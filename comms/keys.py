"""The Zenoh key table. Every key is rooted at a run prefix so two runs never mix.

| key | producer | phase | payload |
| --- | --- | --- | --- |
| <prefix>/clock | ground (master) | - | clock message (lockstep.py) |
| <prefix>/clock/<phase> | ground (master) | - | the same, for that phase only (and stop) |
| <prefix>/ack/<node> | every participant | - | tick, phase, step time (us) |
| <prefix>/alive/<node> | every node | - | liveliness token |
| <prefix>/uav/<sysid>/fc/tx | vehicle <sysid> | SENSE | MAVLink telemetry frames |
| <prefix>/uav/<sysid>/truth | vehicle <sysid> | SENSE | SWARM_TRUTH, SWARM_PLATE_TRUTH |
| <prefix>/uav/<sysid>/fc/rx | companion <sysid> | DECIDE | MAVLink commands to the FC |
| <prefix>/uav/<sysid>/radio/tx | companion <sysid> | DECIDE | frames sent over the air |
| <prefix>/uav/<sysid>/onboard | companion <sysid> | DECIDE | onboard state (NAMED_VALUE_INT) |
| <prefix>/uav/<sysid>/radio/rx | comms | CHANNEL | LINK_RSSI, frames, LINK_REMOTE_RSSI, ADSB |
| <prefix>/channel/rx | ground (scripts) | - | PARAM_SET to the channel (sysid 250) |
| <prefix>/events | ground | - | events.jsonl entries, one JSON object a payload |
| <prefix>/links | comms | CHANNEL | true link table (numpy records, `comms.channel.LINK_DTYPE`) |
| <prefix>/pod/<pod>/status | pod <pod> | - | JSON: its members that ended (exit code), froze |
| <prefix>/pod/<pod>/signal | ground | - | JSON: kill or freeze one member of the pod |
| <prefix>/agent/<name>/status | agent <name> | - | JSON: its pids; each node's exit, log tail |
| <prefix>/agent/<name>/signal | ground | - | JSON: a signal for one of the agent's nodes |
| swarmlink/agents/<name>/alive | agent <name> | - | liveliness token (before any run) |
| swarmlink/agents/<name>/assign | ground | - | JSON: run prefix, resolved scenario, nodes |

Stamped payloads carry ``(tick, phase)`` in the Zenoh attachment; the payload
itself is plain MAVLink v2, so any MAVLink tool can read a capture.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

AGENTS_ROOT = "swarmlink/agents"  # agents wait here, before any run prefix exists
#: an agent's (a host's) name: one key segment, so never a Zenoh wildcard (``*``, ``$*``), a
#: ``/`` or ``..``, and short enough for a certificate's common name (the TLS identity)
AGENT_NAME = re.compile(r"[A-Za-z0-9_-]{1,63}")
AGENT_NAME_RULE = "1-63 letters, digits, '-' and '_'"  # as in "a name of ..."
_UAV_KEY = re.compile(r"(?:.*/)?uav/(\d+)/(fc/tx|fc/rx|radio/tx|radio/rx|onboard|truth)")


@functools.lru_cache(maxsize=4096)
def uav_of(key: str) -> tuple[int, str] | None:
    """(sysid, leaf) of a ``<prefix>/uav/<sysid>/<leaf>`` key (leaf ``fc/tx``, ``truth``,
    ...), None for any other key; cached, since the same keys come every tick."""
    m = _UAV_KEY.fullmatch(key)
    return None if m is None else (int(m.group(1)), m.group(2))


def node_of(key: str) -> str:
    """The node of a ``<prefix>/ack/<node>`` or ``<prefix>/alive/<node>`` key."""
    return key.rsplit("/", 1)[-1]


def agent_alive(name: str) -> str:
    return f"{AGENTS_ROOT}/{name}/alive"


def agent_assign(name: str) -> str:
    return f"{AGENTS_ROOT}/{name}/assign"


@dataclass(frozen=True)
class Keys:
    prefix: str

    @property
    def clock(self) -> str:
        return f"{self.prefix}/clock"

    def clock_phase(self, phase_name: str) -> str:
        """The clock messages of one phase (``sense``, ``channel``, ``decide``) only: what the
        nodes subscribe to, so that each hears its own phases, not all three."""
        return f"{self.prefix}/clock/{phase_name.lower()}"

    def ack(self, node: str) -> str:
        return f"{self.prefix}/ack/{node}"

    @property
    def ack_all(self) -> str:
        return f"{self.prefix}/ack/*"

    def alive(self, node: str) -> str:
        return f"{self.prefix}/alive/{node}"

    @property
    def alive_all(self) -> str:
        return f"{self.prefix}/alive/*"

    def fc_tx(self, sysid: int) -> str:
        return f"{self.prefix}/uav/{sysid}/fc/tx"

    def fc_rx(self, sysid: int) -> str:
        return f"{self.prefix}/uav/{sysid}/fc/rx"

    def radio_tx(self, sysid: int) -> str:
        return f"{self.prefix}/uav/{sysid}/radio/tx"

    def radio_rx(self, sysid: int) -> str:
        return f"{self.prefix}/uav/{sysid}/radio/rx"

    def onboard(self, sysid: int) -> str:
        return f"{self.prefix}/uav/{sysid}/onboard"

    def truth(self, sysid: int) -> str:
        return f"{self.prefix}/uav/{sysid}/truth"

    @property
    def channel_rx(self) -> str:
        """Frames to the channel model itself (PARAM_SET of environment values)."""
        return f"{self.prefix}/channel/rx"

    @property
    def events(self) -> str:
        """The run's events as the launcher records them (one JSON object a payload)."""
        return f"{self.prefix}/events"

    @property
    def links(self) -> str:
        return f"{self.prefix}/links"

    def pod_status(self, pod: str) -> str:
        return f"{self.prefix}/pod/{pod}/status"

    def pod_signal(self, pod: str) -> str:
        return f"{self.prefix}/pod/{pod}/signal"

    def agent_status(self, name: str) -> str:
        return f"{self.prefix}/agent/{name}/status"

    def agent_signal(self, name: str) -> str:
        return f"{self.prefix}/agent/{name}/signal"

    def uav_all(self, leaf: str) -> str:
        return f"{self.prefix}/uav/*/{leaf}"


def vehicle_node(sysid: int) -> str:
    return f"vehicle-{sysid}"


def companion_node(sysid: int) -> str:
    return f"companion-{sysid}"


def pod_node(kind: str, sysids) -> str:
    """A pod's name (``[run] pack``): ``pod-vehicle-1-8`` hosts vehicles 1 to 8 (in order;
    not necessarily every sysid between)."""
    return f"pod-{kind}-{sysids[0]}-{sysids[-1]}"


COMMS_NODE = "comms"
RECORDER_NODE = "recorder"  # the Rerun recorder (ground.rerun.node)
