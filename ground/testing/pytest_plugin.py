"""A pytest plugin (registered by the package) with a fixture that drives a live swarm.

    def test_hold(swarm):
        s = swarm("swarm_small", mode="multiprocess")      # or mode="inprocess"
        s.run_until(2.0)
        ack = s.command(1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0)  # waits for the ACK
        s.step(10)
        assert s.latest(1, "GLOBAL_POSITION_INT").vx == 0

The test owns the clock: nothing moves between calls. Both modes run the same
participants in lockstep, so the same scenario and seed read the same
telemetry at the same sim time. Every handle is closed at the end of the test.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest


class SwarmError(AssertionError):
    pass


class Swarm:
    """A scenario in lockstep that a test steps, reads and commands."""

    def __init__(self, scenario: str, out_dir: Path, *, mode: str = "inprocess",
                 overrides: tuple[str, ...] = (), seed: int | None = None) -> None:
        from comms.codec import Encoder
        from comms.dialect import swarmlink as mav
        from comms.scenario import load_scenario
        from ground.run.script import GCS_SYSID
        from ground.start import MODES, open_run

        if mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, found {mode!r}")
        self.scn = load_scenario(scenario, tuple(overrides) + ("run.mode=lockstep",), seed=seed)
        self.mode = mode
        self.encoder = Encoder(GCS_SYSID, mav.MAV_COMP_ID_MISSIONPLANNER)
        from comms.signing import Signer, parse_key

        self.signer = Signer(parse_key(self.scn.gcs.signing_key), link_id=3) \
            if self.scn.gcs.signing_key else None
        self._telemetry: dict[int, list] = defaultdict(list)  # sysid -> messages since read
        self._latest: dict[tuple[int, str], Any] = {}
        self._tick = 0
        options = {"show_progress": False} if mode == "multiprocess" else {}
        self._run = open_run(self.scn, out_dir, mode, **options)
        self._run.listen(self._on_payload)
        self._run.start()
        self.keys = self._run.keys

    # ------------------------------------------------------------------ reading
    def _on_payload(self, key: str, tick: int, payload: bytes) -> None:
        if not key.endswith("/fc/tx"):
            return
        from comms.codec import decode
        from comms.keys import uav_of

        sysid = uav_of(key)[0]
        for msg in decode(payload):
            self._telemetry[sysid].append(msg)
            self._latest[(sysid, msg.get_type())] = msg

    @property
    def tick(self) -> int:
        return self._tick

    @property
    def t_s(self) -> float:
        """Sim time of the last tick run."""
        return (self._tick - 1) * self.scn.run.dt_s

    def telemetry(self, sysid: int) -> list:
        """Every decoded message vehicle ``sysid`` sent since the last call."""
        self._synced()
        out, self._telemetry[sysid] = self._telemetry[sysid], []
        return out

    def latest(self, sysid: int, msg_type: str):
        self._synced()
        return self._latest.get((sysid, msg_type))

    def _synced(self):
        self._run.sync()
        return self._run.recorder

    def metrics(self) -> dict[str, Any]:
        """The metrics of the ticks run so far (wall-clock fields are zero)."""
        return self._synced().metrics(mode=self.mode, wall_s=0.0)

    def events(self) -> list[dict[str, Any]]:
        return sorted(self._synced().events, key=lambda e: e["t_s"])

    # ------------------------------------------------------------------ driving
    def step(self, ticks: int = 1) -> None:
        for _ in range(ticks):
            if self._tick >= self.scn.run.ticks:
                raise SwarmError(f"the scenario ends at tick {self.scn.run.ticks}")
            if not self._run.step():
                raise SwarmError("the run stopped")
            self._tick += 1

    def run_until(self, t_s: float) -> None:
        """Step until the last tick run is at sim time ``t_s`` (or just past it)."""
        while self.t_s < t_s - 1e-9:
            self.step()

    def send(self, sysid: int, msg) -> None:
        """A MAVLink message to vehicle ``sysid``, from a ground-station identity."""
        frame = self.encoder.pack(msg)
        self.send_raw(self.keys.fc_rx(sysid), self.signer.sign(frame) if self.signer else frame)

    def send_raw(self, key: str, payload: bytes) -> None:
        """Any bytes, unstamped, onto any key (fuzzing, foreign tools)."""
        self._run.send(key, payload)

    def command(self, sysid: int, command: int, *params: float, timeout_s: float = 2.0):
        """Send COMMAND_LONG and step until its COMMAND_ACK; returns the ACK."""
        from comms.dialect import swarmlink as mav

        p = list(params) + [0.0] * (7 - len(params))
        self.send(sysid, mav.MAVLink_command_long_message(sysid, mav.MAV_COMP_ID_AUTOPILOT1,
                                                          command, 0, *p))
        deadline = self.t_s + timeout_s
        pending: list = []
        while True:
            self.step()
            fresh = self.telemetry(sysid)
            pending += fresh
            for msg in fresh:
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    self._telemetry[sysid] = [m for m in pending if m is not msg]
                    return msg
            if self.t_s >= deadline:
                raise SwarmError(f"no COMMAND_ACK for command {command} from vehicle {sysid} "
                                 f"within {timeout_s:g} s of sim time")

    def close(self) -> dict[str, Any]:
        return self._run.finish().metrics


@pytest.fixture
def swarm(tmp_path):
    """Factory: ``swarm(scenario, mode="inprocess"|"multiprocess", overrides=(), seed=None)``."""
    handles: list[Swarm] = []

    def start(scenario: str, **kwargs) -> Swarm:
        handle = Swarm(scenario, tmp_path / f"swarm{len(handles)}", **kwargs)
        handles.append(handle)
        return handle

    yield start
    for handle in handles:
        handle.close()
