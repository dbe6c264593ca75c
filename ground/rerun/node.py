"""The Rerun recorder (``python -m ground.rerun.node``): the only process that imports rerun.

It is no lockstep participant (it never slows the barrier): it subscribes to
the truth, the true link table, the onboard reports and the launcher's events,
and logs each on the ``sim_time`` (duration) and ``tick`` (sequence) timelines
of the payload's stamp, into ``run.rrd``. The stop message, SIGTERM or SIGINT
make it flush and close the file with its footer.

What it logs is queued in Zenoh and drained by one worker thread
(`ground.rerun.drain`), so a recorder that falls behind never holds up Zenoh's receive
path, whose back-pressure (congestion control BLOCK) would stall the launcher's router
and with it the clock and the acks. In realtime that worker runs at ``SCHED_IDLE``,
on the CPU no node of the tick needs, and at normal priority while it is more than a
few seconds behind. It logs everything queued before it closes the file, says in its
log when it runs behind (``backlog``), and exits 1 if the worker dies, which fails the
run.

Entity paths (see the README): ``world/uav/<sysid>`` (position, label; red
while GPS is denied), ``world/uav/<sysid>/trail``, ``world/uav/<sysid>/antenna``
(boresight arrows), ``world/uav/<sysid>/beam`` (main-lobe fans),
``world/uav/<sysid>/sensing`` (sensing circle, with sense-and-avoid),
``world/collisions``,
``world/links`` (every tick, one strip per pair with an active link at that
tick's positions, coloured by the margin over the sensitivity, grey when down),
``world/blockage``, ``world/uav/<i>/estimate/<j>`` (UAV i's estimate of j, with
its 2-sigma position ellipse), ``plots/estimation/<i>/<j>/position_sd_m``,
``plots/links/rssi_dbm``, ``plots/links/delivered_ratio``,
``plots/links/pointing_error_deg`` (one entity each, one series per link; with more
than 6 links one sub-entity ``.../uav_<rx>`` per receiving UAV), ``legend`` (what the
colours mean),
``plots/run/real_time_factor``, ``plots/nodes/<node>/step_ms``, ``events``; with a
``[cooperative]`` section also ``world/formation`` (the live graph's edges j -> i as
arrows at that tick's positions, from the leader in its colour),
``plots/formation/error_m`` (one series per follower, from truth) and
``plots/formation/lambda_r`` (`ground.record.formation_monitor`, the same numbers as formation.csv).
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import threading
import time

from comms.bus import ZenohBus
from comms.keys import RECORDER_NODE, companion_node, node_of, uav_of
from comms.lockstep import MASTER_NODE, ClockMessage, decode_acks, decode_stamp
from comms.process import process_start
from comms.shell import stop_on_signals
from ground.rerun.drain import Drain
from ground.rerun.scene import RerunRecorder
from ground.rerun.style import blueprint

log = logging.getLogger(__name__)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="swarmlink Rerun recorder")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--bus", required=True)
    parser.add_argument("--rrd", required=True, help="the .rrd file to write")
    parser.add_argument("--viewer", action="store_true", help="also stream to a Rerun viewer")
    args = parser.parse_args(argv)
    scn, cfg, keys = process_start(args.scenario, args.bus)
    import rerun as rr
    import rerun.blueprint as rrb

    rec = rr.RecordingStream("swarmlink", recording_id=cfg.prefix.replace("/", "-"))
    if args.viewer:
        rec.spawn(default_blueprint=blueprint(rrb, scn))
        rec.set_sinks(rr.FileSink(args.rrd), rr.GrpcSink())
    else:
        rec.save(args.rrd, default_blueprint=blueprint(rrb, scn))
    recorder = RerunRecorder(rr, rec, scn, live=args.viewer)
    # rerun's modules and the recorder's set-up live as long as the process: out of the
    # cyclic collector's sight, as in the fork server. A full collection walked them (and
    # the rows then held per entity) every few seconds: 86 ms of CPU at 32 UAVs, 3 ms now
    gc.collect()
    gc.freeze()
    stop = threading.Event()
    drain = Drain(scn.run.dt_s, idle=scn.run.mode == "realtime", on_failure=stop.set)

    def on_truth(key: str, payload: bytes, att: bytes | None) -> None:
        stamp = decode_stamp(att)
        if stamp is not None:
            recorder.truth(uav_of(key)[0], stamp[0], payload)
            drain.logged_tick = max(drain.logged_tick, stamp[0])

    def on_links(_key: str, payload: bytes, att: bytes | None) -> None:
        stamp = decode_stamp(att)
        if stamp is not None:
            recorder.link_table(stamp[0], payload)

    def on_onboard(key: str, payload: bytes, _att: bytes | None) -> None:
        recorder.onboard(uav_of(key)[0], payload)

    def on_ack(key: str, payload: bytes, _att: bytes | None) -> None:
        ack = decode_acks(node_of(key), payload)  # a pod's: each member's step time
        for name, step_us in ack[2] if ack is not None else ():
            recorder.step_time(name, ack[0], step_us)

    def on_event(_key: str, payload: bytes, _att: bytes | None) -> None:
        recorder.event(json.loads(payload))

    final: dict[str, object] = {}

    def on_clock(_key: str, payload: bytes, _att: bytes | None) -> None:
        msg = ClockMessage.decode(payload)
        drain.clock_tick = max(drain.clock_tick, msg.tick)
        drain.work.set()
        if msg.stop:
            final["tick"], final["lost"] = msg.tick, set(msg.lost)
            stop.set()

    def complete() -> bool:
        """The last tick's truth of every vehicle still in the run and its link table are
        logged, and every companion still in it has its last tick's own estimate logged
        (keys in no fixed order among themselves: the link tables once came three ticks
        after the estimates, and the recording failed its own check)."""
        if "tick" not in final:
            return True  # stopped by a signal or the launcher's loss: nothing to wait for
        last = final["tick"] - 1
        if last < 0:
            return True
        with recorder.lock:
            return (recorder.coverage.has_tick(last, final["lost"])
                    and all(t >= last for s, t in recorder.last_estimate.items()
                            if companion_node(s) not in final["lost"]))

    stop_on_signals(stop, "closing the recording")
    with ZenohBus(cfg) as bus:
        for expr, handler in ((keys.uav_all("truth"), on_truth), (keys.links, on_links),
                              (keys.uav_all("onboard"), on_onboard),
                              (keys.events, on_event), (keys.ack_all, on_ack)):
            drain.add(bus.subscribe_queue(expr), handler)
        drain.start()
        bus.subscribe(keys.clock, on_clock)
        bus.subscribe_liveliness(keys.alive(MASTER_NODE),
                                 lambda _k, alive: None if alive else stop.set())
        bus.declare_token(keys.alive(RECORDER_NODE))
        while not stop.wait(0.2):
            drain.supervise()
        drain.hurry()
        # the stop message can overtake the last samples: wait for the last tick's truth
        # to be logged (<= 2 s), then log whatever else is queued
        deadline = time.monotonic() + 2.0
        while not drain.failure and not complete() and time.monotonic() < deadline:
            drain.work.set()
            stop.wait(0.01)
        drain.finish()
    if drain.failure:
        log.error("recorder failed: %s", drain.failure[0])
        recorder.finish()
        with recorder.lock:
            rec.flush()
            rec.disconnect()
        return 1
    recorder.finish()
    with recorder.lock:
        rec.flush()
        rec.disconnect()
    log.info("wrote %s: %d truth samples, %d ticks with link tables", args.rrd,
             recorder.truth_samples, recorder.logged_ticks)
    if "tick" in final:  # the recorder's own confirmation: every tick up to the stop is in
        gaps = recorder.coverage.missing(final["tick"], final["lost"])
        if gaps:
            log.error("recording incomplete: no %s", "; no ".join(gaps))
            return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
