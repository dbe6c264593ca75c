"""One companion computer's onboard software: a pipeline of apps, pure of any bus.

Each tick the process shell (`controllers.node`) decodes what arrived, the own
flight controller's telemetry (`controllers.companion_wire.OwnTelemetry`) and what the radio
delivered (`controllers.companion_wire.RadioTick`), and hands it to `Companion.step`, which
steps the UAV's apps (`controllers.apps`; chosen by `controllers.app_loading`) in order on
one `Tick`:

1. ``estimator``: the own navigation and every neighbour's estimate (built in: UKF +
   MPCM and the intention estimator, `estimators.onboard`);
2. ``avoidance``: the sense-and-avoid protocol (built in: `controllers.sense_avoid`);
3. ``formation``: a follower's cooperative law (built in: `controllers.formation`), no
   setpoint while avoidance steers (it has the right of way);
4. ``antenna_controller``: the plate headings (built in: `controllers.antenna`, the RSSI
   learners and the pointing);
5. the extra apps of ``[onboard] apps``, in order.

Each app gets an `AppInput` (with what the apps before it returned) and returns an
`AppOutput`; the companion turns its commands into MAVLink for the flight controller
(gimbal-manager commands, a velocity setpoint, hold / resume), signed when the scenario
signs, and its messages, values and text into reports for the recorder. An app's
exception fails the step with an `AppError` naming the app; what a user's app prints
goes to the log. Truth never reaches an app (`controllers.apps.onboard_plan`).
"""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass, field
from types import MappingProxyType

from comms import random_streams
from comms.codec import MAV_COMP_ID_ONBOARD_COMPUTER, Encoder
from comms.dialect import swarmlink as mav
from comms.scenario import Scenario
from comms.signing import Signer, parse_key
from comms.stage_timing import Stages
from comms.units import msec32
from controllers import companion_wire as wire
from controllers.app_loading import Placed, apps_of, build
from controllers.apps import App, AppContext, AppError, AppInput, check_output, onboard_plan
from controllers.companion_wire import Acks, OwnTelemetry, RadioTick

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Tick:
    """What one tick brings the onboard apps: the time, the own flight controller's
    telemetry, and what the radio delivered."""

    tick: int
    t_s: float
    own: OwnTelemetry
    radio: RadioTick


@dataclass
class Emitted:
    """What the apps sent: ``commands`` to the flight controller (``fc/rx``, signed by the
    companion), ``reports`` for the recorder (``onboard``), ``radio`` over the air
    (``radio/tx``); packed MAVLink frames."""

    commands: list[bytes] = field(default_factory=list)
    reports: list[bytes] = field(default_factory=list)
    radio: list[bytes] = field(default_factory=list)


class _LogLines:
    """A user app's stdout, as log lines (the CLI's own output stays its own)."""

    def __init__(self, name: str) -> None:
        self.name, self.pending = name, ""

    def write(self, text: str) -> int:
        *lines, self.pending = (self.pending + text).split("\n")
        for line in lines:
            log.info("app %s: %s", self.name, line)
        return len(text)

    def flush(self) -> None:
        pass


class Companion:
    """The onboard software of UAV ``sysid``: its apps, in pipeline order."""

    def __init__(self, scn: Scenario, sysid: int, batched: bool) -> None:
        self.scn, self.sysid, self.batched = scn, sysid, batched
        self.encoder = Encoder(sysid, MAV_COMP_ID_ONBOARD_COMPUTER)
        # the companion holds the key too: its commands must pass the vehicle's check
        self.signer = Signer(parse_key(scn.gcs.signing_key), link_id=1) \
            if scn.gcs.signing_key else None
        self.acks = Acks()
        self.plate_peer = {i + 1: m.peer for i, m in enumerate(scn.vehicle(sysid).antennas)}
        plan = onboard_plan(scn)
        self.apps: list[tuple[Placed, App]] = []
        for placed in apps_of(scn, sysid):
            spec = placed.spec
            rng = random_streams.stream(scn.run.seed, sysid, random_streams.ONBOARD) \
                if spec.slot == "avoidance" else \
                random_streams.app_stream(scn.run.seed, sysid, f"{spec.slot}/{spec.name}")
            ctx = AppContext(sysid, scn.run.dt_s, plan, placed.params, rng,
                             MappingProxyType(dict(self.plate_peer)), spec.name, batched)
            self.apps.append((placed, build(placed, ctx)))
        self._stdout = {p.spec.name: _LogLines(p.spec.name) for p, _ in self.apps
                        if not p.spec.builtin}
        self.rssi_models: dict = {}  # learned per peer, the latest any app returned
        self.sent_velocity: tuple[float, float] | None = None  # the last tick's setpoint
        self._unacked_warned = False
        self.stepping: tuple[str, float, int] | None = None  # (app, since, tick) while stepping
        self.timing = Stages()
        # built-in apps' work for later ticks, done once a tick's outputs are out
        self._between = [app.between_ticks for p, app in self.apps
                         if p.spec.builtin and callable(getattr(app, "between_ticks", None))]

    def between_ticks(self) -> None:
        """What the built-in apps can do for later ticks once this tick's outputs are out
        (the antenna controller's staggered RSSI fits): it changes no result, only when the
        CPU is spent, off the next tick's deadline."""
        for work in self._between:
            work()

    def app(self, slot: str) -> App | None:
        """The app in ``slot`` (None if the slot is empty)."""
        return next((a for p, a in self.apps if p.spec.slot == slot), None)

    @property
    def estimators(self):
        """The built-in estimator's `estimators.onboard.OnboardEstimators` (tests, replay)."""
        return getattr(self.app("estimator"), "estimators", None)

    @property
    def antennas(self):
        """The built-in antenna controller's `controllers.antenna.AntennaControl`."""
        return getattr(self.app("antenna_controller"), "control", None)

    def step(self, tick: Tick) -> Emitted:
        """Every app on this tick, in order; the commands signed (if the scenario signs)."""
        out = Emitted()
        navigation, neighbours, avoiding = None, MappingProxyType({}), False
        models = MappingProxyType(self.rssi_models)
        commanded, self.sent_velocity = self.sent_velocity, None
        for placed, app in self.apps:
            spec = placed.spec
            inp = AppInput(tick.tick, tick.t_s, tick.own, tick.radio.heard, tick.radio.traffic,
                           navigation, neighbours, models, avoiding, commanded)
            with self.timing(spec.slot if spec.slot != "app" else spec.name):
                result = self._step(spec, app, inp)
                if not spec.builtin:  # what a user's app returns is checked at the boundary
                    result = check_output(spec.name, result, self.plate_peer)
            if result.navigation is not None:
                navigation = result.navigation
            if result.neighbours is not None:
                neighbours = MappingProxyType(result.neighbours)
            if result.avoiding is not None:
                avoiding = result.avoiding
            self.rssi_models.update(result.rssi_models)
            self._emit(result, tick.t_s, out)
        if self.signer is not None:
            out.commands = [self.signer.sign(f) for f in out.commands]
        self.timing.steps += 1
        return out

    def _step(self, spec, app: App, inp: AppInput):
        self.stepping = (spec.name, time.monotonic(), inp.tick)  # for `stuck`
        try:
            if spec.builtin:
                return app.step(inp)
            with contextlib.redirect_stdout(self._stdout[spec.name]):
                return app.step(inp)
        except AppError:
            raise
        except Exception as exc:
            last = str(exc).strip().splitlines()[-1] if str(exc).strip() else ""
            raise AppError(f"app {spec.name} ({spec.slot}): step raised "
                           f"{type(exc).__name__}: {last}") from exc
        finally:
            self.stepping = None

    def stuck(self, after_s: float) -> str | None:
        """A line naming the app whose step has run for more than ``after_s`` (wall time),
        if one has: what a watchdog logs, so that a companion lost for a missing ack says
        which app held it (`controllers.node`)."""
        now = self.stepping
        if now is None or time.monotonic() - now[1] <= after_s:
            return None
        name, started, tick = now
        return f"app {name} has been in its step for {time.monotonic() - started:.1f} s " \
               f"(tick {tick})"

    def _emit(self, result, t_s: float, out: Emitted) -> None:
        """One app's output as frames: its commands, then its reports."""
        pack, sysid = self.encoder.pack, self.sysid
        if result.avoidance is not None:
            out.commands.append(pack(wire.avoidance_command(sysid, result.avoidance, t_s)))
            cmd = result.avoidance
            self.sent_velocity = (cmd.vx_east_mps, cmd.vy_north_mps) \
                if cmd.kind == "velocity" else None  # a hold or resume flies no setpoint
        if result.velocity_setpoint is not None:
            vx, vy = result.velocity_setpoint
            out.commands.append(pack(wire.velocity_setpoint(sysid, vx, vy, t_s)))
            self.sent_velocity = (float(vx), float(vy))
        if result.acceleration_setpoint is not None:
            ax, ay = result.acceleration_setpoint
            out.commands.append(pack(wire.acceleration_setpoint(sysid, ax, ay, t_s)))
            self.sent_velocity = None  # the vehicle flies no velocity setpoint now
        if result.plate_headings:
            for plate, heading in result.plate_headings.items():
                out.commands.append(pack(wire.plate_command(sysid, plate, heading)))
            self._count_gimbal(len(result.plate_headings))
        out.reports += [pack(m) for m in result.messages]
        out.radio += [pack(m) for m in result.over_air]
        for name, value in result.values.items():
            out.reports.append(pack(mav.MAVLink_named_value_float_message(
                msec32(t_s), name.encode(), float(value))))
        for line in result.text:
            out.reports.append(pack(mav.MAVLink_statustext_message(
                mav.MAV_SEVERITY_INFO, line.encode()[:50])))

    def _count_gimbal(self, sent: int) -> None:
        acks = self.acks
        acks.gimbal_sent += sent
        if acks.gimbal_unacked > 3 * max(1, len(self.plate_peer)) and not self._unacked_warned:
            # each command is answered by the next tick: more outstanding means a lost link
            log.warning("%d gimbal commands without an ACK from the flight controller",
                        acks.gimbal_unacked)
            self._unacked_warned = True
