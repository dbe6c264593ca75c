"""comms.channel_wire: what each receiver's radio delivers, in the order the companions read."""

from __future__ import annotations

import numpy as np

from comms.channel import LinkTable, VehicleTruth
from comms.channel_wire import deliveries, traffic_reports
from comms.codec import Encoder, decode
from comms.dialect import swarmlink as mav
from comms.geo import Home
from comms.params import CHANNEL_SYSID


def names(frames):
    return [m.get_type() for f in frames for m in decode(f)]


def test_link_reports_then_delivered_frames_then_remote_rssi_when_the_reverse_delivered():
    table = LinkTable(tx=np.array([1, 2]), rx=np.array([2, 1]), active=np.array([True, True]),
                      rssi_dbm=np.array([-60.0, -70.0]), mean_rssi_dbm=np.zeros(2),
                      pointing_error_rad=np.zeros(2), p_deliver=np.ones(2),
                      delivered=np.array([1, 0]), dropped=np.array([0, 0]))
    enc1 = Encoder(1, mav.MAV_COMP_ID_ONBOARD_COMPUTER)
    sent = {1: [enc1.pack(mav.MAVLink_heartbeat_message(18, 8, 0, 0, 0, 3))], 2: []}
    out = deliveries(table, sent, [[True], []], [1, 0], {(2, 1): 1, (1, 2): 1},
                     Encoder(CHANNEL_SYSID, mav.MAV_COMP_ID_TELEMETRY_RADIO), 1.5, (1, 2))
    # 2 hears 1 (LINK_RSSI, then 1's heartbeat); 1 delivered to 2, so 2's radio gets back
    # 1's reading of 2 (LINK_REMOTE_RSSI); 2 delivered nothing, so 1 gets no such report
    assert names(out[2]) == ["LINK_RSSI", "HEARTBEAT", "LINK_REMOTE_RSSI"]
    assert names(out[1]) == ["LINK_RSSI"]
    rssi, remote = decode(out[2][0])[0], decode(out[2][2])[0]
    assert (rssi.peer_sysid, rssi.time_usec, rssi.delivered) == (1, 1_500_000, 1)
    assert remote.rssi_dbm == -70.0 and remote.peer_sysid == 1  # 1 heard 2 at -70 dBm


def test_traffic_within_range_one_report_per_sensed_vehicle():
    truths = {s: VehicleTruth(s, (x, 0.0, 100.0), 0.0, {}, 12.0)
              for s, x in ((1, 0.0), (2, 10.0), (3, 100.0))}
    enc = Encoder(CHANNEL_SYSID, mav.MAV_COMP_ID_TELEMETRY_RADIO)
    out = traffic_reports(truths, 25.0, None, Home(32.0, -97.0, 180.0), enc)
    assert [rx for rx, _ in out] == [1, 2]  # 1 senses 2, 2 senses 1; 3 is out of range
    first = decode(out[0][1])[0]
    assert first.get_type() == "ADSB_VEHICLE" and first.ICAO_address == 2
    assert first.hor_velocity == 1200 and first.heading == 9000  # 12 m/s east: compass 90 deg
