"""MAVLink 2 signing: a vehicle with a key acts only on signed, fresh commands."""

from __future__ import annotations

import pytest

from comms.codec import Encoder, decode, frames
from comms.dialect import swarmlink as mav
from comms.keys import Keys
from comms.lockstep import Phase
from comms.signing import Signer, Verifier, parse_key
from tests.conftest import make_scenario
from vehicles.node import VehicleNode

KEY_HEX = "42" * 32
KEY = parse_key(KEY_HEX)
KEYS = Keys("t")


def vehicle():
    scn = make_scenario(gcs={"signing_key": KEY_HEX})
    node = VehicleNode(scn, 1, KEYS, has_companion=False)
    return node


def hold_command(enc: Encoder) -> bytes:
    return enc.pack(mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_DO_PAUSE_CONTINUE, 0,
                                                     0, 0, 0, 0, 0, 0, 0))


def acks(node, tick, rx):
    out = node.step(tick, Phase.SENSE, tick * 0.1, {KEYS.fc_rx(1): rx})
    return [m for m in decode(out[KEYS.fc_tx(1)]) if m.get_type() == "COMMAND_ACK"]


def test_unsigned_wrong_key_and_replayed_commands_are_all_refused():
    node = vehicle()
    enc = Encoder(255, 190)
    good = Signer(KEY, link_id=0)
    bad = Signer(bytes(32), link_id=0)
    replayed = good.sign(hold_command(enc))
    assert acks(node, 0, replayed)[0].result == mav.MAV_RESULT_ACCEPTED  # the original
    node.state = node.state._replace(hold=False)  # undo it, then try to replay it
    for tick in range(1, 1001):
        rx = hold_command(enc) + bad.sign(hold_command(enc)) + replayed
        assert acks(node, tick, rx) == []
    assert not node.state.hold  # none of the 3,000 took effect
    assert node.verifier.rejected == {"unsigned": 1000, "bad_signature": 1000, "replay": 1000}


def test_a_forged_future_timestamp_does_not_lock_the_real_sender_out():
    node = vehicle()
    enc = Encoder(255, 190)
    forger = Signer(bytes(range(32)), link_id=0, start_timestamp=2**47)  # wrong key, far future
    real = Signer(KEY, link_id=0)
    assert acks(node, 0, forger.sign(hold_command(enc))) == []
    reply = acks(node, 1, real.sign(hold_command(enc)))
    assert reply and reply[0].result == mav.MAV_RESULT_ACCEPTED and node.state.hold


def test_pymavlink_accepts_our_signatures_and_heartbeats_pass_unsigned():
    enc = Encoder(255, 190)
    signed = Signer(KEY).sign(hold_command(enc))
    parser = mav.MAVLink(None)
    parser.signing.secret_key = KEY
    parser.robust_parsing = True
    assert parser.parse_buffer(signed)[0].get_type() == "COMMAND_LONG"
    assert parser.signing.goodsig_count == 1
    v = Verifier(KEY)
    hb = enc.pack(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    (msg, raw), = frames(hb)
    assert v.accept(msg, raw)


def test_rejections_are_reported_in_telemetry():
    node = vehicle()
    enc = Encoder(255, 190)
    node.step(0, Phase.SENSE, 0.0, {KEYS.fc_rx(1): hold_command(enc)})
    out = node.step(10, Phase.SENSE, 1.0, {KEYS.fc_rx(1): b""})
    values = [m.value for m in decode(out[KEYS.fc_tx(1)]) if m.get_type() == "NAMED_VALUE_INT"]
    assert values == [1]


def test_bad_keys_are_refused_at_validation():
    with pytest.raises(ValueError):
        parse_key("abc")
    from comms.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="gcs.signing_key"):
        make_scenario(gcs={"signing_key": "zz"})


def test_with_a_key_every_sender_of_the_swarm_signs_scripts_and_companions_included():
    from comms.scenario import load_scenario
    from ground.run.inprocess import InProcessRun

    run = InProcessRun(load_scenario("scripted_swarm", (f"gcs.signing_key='{KEY_HEX}'",)))
    res = run.run_all()
    metrics = res.metrics
    assert res.passed, res.outcomes  # the scripted hold, GPS denial and restore took effect
    assert all(t["signing_rejected"] == 0 for t in metrics["telemetry"].values())
