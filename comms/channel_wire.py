"""The MAVLink boundary of the air-to-air channel: truth in, what each receiver's radio
delivers out (conversion only; the channel's model is `comms.channel`).

Per receiver, in this order (what ``radio/rx`` carries in a tick):

* per linked neighbour in the link table's order: a LINK_RSSI report (the RSSI, the
  receiving antenna, the frames delivered and dropped this tick), then the neighbour's
  frames that got through;
* LINK_REMOTE_RSSI, per neighbour whose frames got through on the reverse link: the RSSI
  at which that neighbour received this vehicle, as a telemetry radio returns it
  (RADIO_STATUS.remrssi);
* ADSB_VEHICLE for every vehicle within the sensing range (one report per sensed
  vehicle and tick, built once).

Every frame is packed by the channel's one `comms.codec.Encoder`, in this order, so the
sequence numbers are the same in every run.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from comms.channel import LinkTable, VehicleTruth
from comms.codec import DecodeStats, Encoder
from comms.dialect import swarmlink as mav
from comms.geo import Home
from comms.traffic import sensed_pairs
from comms.truth import decode_truth
from comms.units import cm_s, compass_cdeg, deg_e7, mm, usec

ADSB_FLAGS = (mav.ADSB_FLAGS_VALID_COORDS | mav.ADSB_FLAGS_VALID_ALTITUDE
              | mav.ADSB_FLAGS_VALID_HEADING | mav.ADSB_FLAGS_SIMULATED)


def truths_from(payloads: Mapping[int, bytes], stats: DecodeStats) -> dict[int, VehicleTruth]:
    """Each vehicle's SWARM_TRUTH of the tick, as the channel's model takes it."""
    out: dict[int, VehicleTruth] = {}
    for sysid, payload in sorted(payloads.items()):
        truth = decode_truth(payload, stats)
        if truth is not None:
            b = truth.body
            out[sysid] = VehicleTruth(sysid, (b.x_m, b.y_m, b.z_m), b.heading_rad,
                                      {p.peer_sysid: p.heading_rad for p in truth.plates},
                                      b.speed_mps)
    return out


def deliveries(table: LinkTable, sent: Mapping[int, list[bytes]], masks, reverse,
               antenna_id: Mapping[tuple[int, int], int], encoder: Encoder, t_s: float,
               sysids) -> dict[int, list[bytes]]:
    """Each receiver's LINK_RSSI reports and delivered frames, then its LINK_REMOTE_RSSI
    (``masks[k]``: which of link k's transmitter's frames got through; ``reverse[k]``:
    the link the other way)."""
    us = usec(t_s)
    per_rx: dict[int, list[bytes]] = {s: [] for s in sysids}
    remote: dict[int, list[bytes]] = {s: [] for s in sysids}
    for k in range(len(table.tx)):
        if not table.active[k]:
            continue
        t, r = int(table.tx[k]), int(table.rx[k])
        per_rx[r].append(encoder.frame(
            mav.MAVLink_link_rssi_message, us, float(table.rssi_dbm[k]), t,
            antenna_id.get((r, t), 0), min(255, int(table.delivered[k])),
            min(255, int(table.dropped[k]))))
        per_rx[r].extend(f for f, ok in zip(sent[t], masks[k], strict=True) if ok)
        # the receiver's radio returns what it measured in its own frames: it reaches
        # the transmitter when the reverse link delivered one this tick
        if table.delivered[reverse[k]] > 0:
            remote[t].append(encoder.frame(
                mav.MAVLink_link_remote_rssi_message, us, float(table.rssi_dbm[k]), r,
                antenna_id.get((t, r), 0)))
    for s in sysids:
        per_rx[s].extend(remote[s])
    return per_rx


def traffic_reports(truths: Mapping[int, VehicleTruth], sense_m: float, box_m: float | None,
                    home: Home, encoder: Encoder) -> list[tuple[int, bytes]]:
    """(receiver, ADSB_VEHICLE frame) for every vehicle within ``sense_m`` of a receiver,
    in receiver then sensed order."""
    ids = list(truths)
    xy = np.array([truths[s].xyz_m[:2] for s in ids]).reshape(-1, 2)
    adsb: dict[int, bytes] = {}  # one report per sensed vehicle, built once
    out = []
    for i, j in zip(*sensed_pairs(xy, sense_m, box_m), strict=True):
        s = ids[j]
        if s not in adsb:
            ts = truths[s]
            lat, lon, alt = home.to_geodetic(*ts.xyz_m)
            adsb[s] = encoder.pack(mav.MAVLink_adsb_vehicle_message(
                s, deg_e7(lat), deg_e7(lon), mav.ADSB_ALTITUDE_TYPE_GEOMETRIC, mm(alt),
                compass_cdeg(ts.heading_rad), min(65535, cm_s(ts.speed_mps)), 0,
                f"UAV{s}".encode(), mav.ADSB_EMITTER_TYPE_UAV, 1, ADSB_FLAGS, 0))
        out.append((ids[i], adsb[s]))
    return out
