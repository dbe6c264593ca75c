"""Key matching, clock messages, stamps and the expected-input rule of the lockstep protocol."""

from __future__ import annotations

import threading

import pytest

from comms.bus import BusConfig, MemoryBus, ZenohBus, free_port, key_matches, zenoh_config
from comms.keys import Keys
from comms.lockstep import ClockMessage, Mode, Phase, decode_stamp, encode_stamp, expected_stamp
from ground.live.launcher import endpoint


@pytest.mark.parametrize("expr,key,ok", [
    ("p/uav/*/truth", "p/uav/3/truth", True),
    ("p/uav/*/truth", "p/uav/3/fc/tx", False),
    ("p/**", "p/uav/3/fc/tx", True),
    ("p/uav/*/fc/tx", "p/uav/12/fc/tx", True),
    ("p/ack/*", "p/ack", False),
    ("p/clock", "p/clock", True),
])
def test_key_matching(expr, key, ok):
    assert key_matches(expr, key) is ok


def test_memory_bus_delivers_to_matching_subscribers_only():
    bus = MemoryBus()
    got = []
    bus.subscribe("p/uav/*/truth", lambda k, p, a: got.append((k, p, a)))
    bus.publisher("p/uav/1/truth").put(b"x", b"st")
    bus.publisher("p/uav/1/fc/tx").put(b"y")
    assert got == [("p/uav/1/truth", b"x", b"st")]


def test_memory_bus_liveliness_history_and_drop():
    bus = MemoryBus()
    bus.declare_token("p/alive/a")
    seen = []
    bus.subscribe_liveliness("p/alive/*", lambda k, alive: seen.append((k, alive)))
    bus.drop_token("p/alive/a")
    assert seen == [("p/alive/a", True), ("p/alive/a", False)]


def test_clock_message_round_trip():
    msg = ClockMessage(42, Phase.DECIDE, 4.2, Mode.REALTIME, False, ("vehicle-3", "comms"))
    assert ClockMessage.decode(msg.encode()) == msg
    stop = ClockMessage(7, Phase.SENSE, 0.7, stop=True)
    assert ClockMessage.decode(stop.encode()) == stop
    loose = ClockMessage(8, Phase.SENSE, 0.8, loose=(("p/uav/1/fc/rx", 2),))
    assert ClockMessage.decode(loose.encode()) == loose


def test_stamps():
    assert decode_stamp(encode_stamp(99, Phase.CHANNEL)) == (99, Phase.CHANNEL)
    assert decode_stamp(None) is None
    assert decode_stamp(b"bad") is None


def test_expected_stamp_rule():
    # a vehicle at SENSE of tick 5 waits for its companion's DECIDE output of tick 4
    assert expected_stamp(5, Phase.SENSE, Phase.DECIDE) == (4, Phase.DECIDE)
    # a companion at DECIDE of tick 5 waits for the channel's output of tick 5
    assert expected_stamp(5, Phase.DECIDE, Phase.CHANNEL) == (5, Phase.CHANNEL)
    # nothing came before tick 0
    assert expected_stamp(0, Phase.SENSE, Phase.DECIDE) is None


def test_key_table_is_rooted_at_the_run_prefix():
    k = Keys("swarmlink/run1")
    assert k.fc_tx(2) == "swarmlink/run1/uav/2/fc/tx"
    assert k.uav_all("truth") == "swarmlink/run1/uav/*/truth"
    assert key_matches(k.uav_all("truth"), k.truth(7))
    assert key_matches(k.ack_all, k.ack("vehicle-3"))


def test_zenoh_config_listens_on_loopback_only_and_scouts_no_multicast():
    cfg = zenoh_config(BusConfig("p", listen=("tcp/127.0.0.1:7001",)))
    text = str(cfg)
    assert "127.0.0.1:7001" in text
    assert "0.0.0.0" not in text and "[::]" not in text
    assert BusConfig.from_json(BusConfig("p", connect=("tcp/127.0.0.1:9",)).to_args()[1]) == \
        BusConfig("p", connect=("tcp/127.0.0.1:9",))


def test_no_session_offers_shared_memory():
    """A router's shared memory has counters for about 351 sessions, and it refused every
    session past them (`tests/integration/test_bus_sessions.py` opens 500)."""
    for mode in ("router", "client", "peer"):
        cfg = zenoh_config(BusConfig("p", mode=mode))
        assert cfg.get_json("transport/shared_memory/enabled") == "false"


@pytest.mark.parametrize("direct", [True, False])
def test_direct_callbacks_run_on_zenohs_receive_thread(direct):
    """A direct callback runs on Zenoh's own (non-Python) receive thread; the default one
    on a Python thread that zenoh-python starts for the subscription."""
    port = free_port()
    seen: list[threading.Thread] = []
    got = threading.Event()

    def callback(key, payload, att):
        seen.append(threading.current_thread())
        got.set()

    with ZenohBus(BusConfig("t", mode="router", listen=(endpoint(port),))) as router, \
            ZenohBus(BusConfig("t", mode="client", connect=(endpoint(port),))) as client:
        client.subscribe("t/x", callback, direct=direct)
        put = router.publisher("t/x").put
        for _ in range(200):  # until the subscription has reached the router (<= 10 s)
            put(b"ping")
            if got.wait(0.05):
                break
    assert seen, "no sample arrived in 10 s"
    foreign = isinstance(seen[0], threading._DummyThread)  # not started by Python
    assert foreign == direct


def test_free_ports_are_below_the_ephemeral_range_bindable_and_never_repeated():
    """An ephemeral port can become an outgoing connection's source before a listener
    opens on it ("Address already in use" in a clean-clone CI run): free_port draws
    below the kernel's range, and never the same port twice in a process."""
    import socket

    from comms.bus import _ephemeral_range

    low, _ = _ephemeral_range()
    ports = [free_port() for _ in range(50)]
    assert len(set(ports)) == 50 and all(1024 <= p < low for p in ports)
    with socket.socket() as s:
        s.bind(("127.0.0.1", ports[-1]))
