"""LINK_REMOTE_RSSI: the channel returns to each transmitter the RSSI its neighbour measured,
as a telemetry radio does (RADIO_STATUS.remrssi), when the reverse link delivered."""

from __future__ import annotations

from comms.codec import frames
from comms.keys import Keys
from comms.scenario import load_scenario
from ground.run.inprocess import PREFIX, InProcessRun


def test_each_transmitter_gets_its_neighbours_reading_when_the_reverse_link_delivered():
    scn = load_scenario("acda_pair", ("run.duration_s=3",))
    keys = Keys(PREFIX)
    rx = {keys.radio_rx(s): s for s in scn.sysids}
    got: dict[tuple[int, int], list] = {}
    run = InProcessRun(scn)
    run.listen(lambda key, tick, payload: got.__setitem__((tick, rx[key]), [
        m for m, _ in frames(payload)]) if key in rx else None)
    run.run_all()
    with_report = without = 0
    for (tick, sysid), msgs in got.items():
        peer = 3 - sysid
        heard = next(m for m in msgs if m.get_type() == "LINK_RSSI" and m.peer_sysid == peer)
        remote = [m for m in msgs if m.get_type() == "LINK_REMOTE_RSSI"]
        if heard.delivered == 0:  # nothing came back from the neighbour: nor did its reading
            assert remote == [], (tick, sysid)
            without += 1
            continue
        assert len(remote) == 1 and remote[0].peer_sysid == peer, (tick, sysid)
        # what the neighbour's LINK_RSSI said of us this tick, to the bit
        theirs = next(m for m in got[(tick, peer)]
                      if m.get_type() == "LINK_RSSI" and m.peer_sysid == sysid)
        assert remote[0].rssi_dbm == theirs.rssi_dbm and remote[0].time_usec == theirs.time_usec
        assert remote[0].antenna_id == 1  # the own plate towards the neighbour
        with_report += 1
    assert with_report > 40 and without >= 2  # tick 0 sends nothing: no reports then
