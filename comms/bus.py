"""The message bus: a Zenoh session factory and an in-memory fake with the same shape.

Every process opens exactly one `ZenohBus` with ``with``. Defaults follow the
facts measured on these machines (docs/architecture.md): listen only on
explicit 127.0.0.1 endpoints, multicast scouting off, gossip off, reliable
delivery with congestion control BLOCK on every publisher. The launcher's
session is a router; the nodes connect to it (see `ground.live.launcher.NODE_MODE`
for why they are clients rather than peers).

`MemoryBus` delivers synchronously inside one process, for unit tests of node
logic; it matches key expressions with the same ``*``/``**`` rules.

Not used, on purpose: Zenoh's ``transport/unicast/lowlatency`` (measured here:
a raw 32-worker barrier runs about 25 % faster, a 32-vehicle swarm 0-4 %) has
no fragmentation, so any payload over 64 KB (the channel's link table of a
large swarm) would fail.
"""

from __future__ import annotations

import json
import logging
import os
import random
import re
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from comms import CommsError

log = logging.getLogger(__name__)

Callback = Callable[[str, bytes, bytes | None], None]
LivelinessCallback = Callable[[str, bool], None]


EPHEMERAL_DEFAULT = (32768, 60999)  # Linux's ip_local_port_range, if it cannot be read
_handed_out: set[int] = set()  # the ports free_port gave this process


def _ephemeral_range() -> tuple[int, int]:
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            low, high = (int(x) for x in f.read().split())
        return low, high
    except (OSError, ValueError):
        return EPHEMERAL_DEFAULT


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now, for a listener opened
    next. It is drawn below the kernel's ephemeral range: a port the kernel handed out as
    free (bind to 0) can be taken as some outgoing connection's source port before the
    listener opens (it failed a clean-clone CI run: "Address already in use"). A port
    given once is not given again by this process."""
    low, _ = _ephemeral_range()
    first = max(1024, low - 12000)
    rng = random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little"))
    for _ in range(200):
        port = rng.randrange(first, low)
        if port in _handed_out:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        _handed_out.add(port)
        return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:  # a crowded range
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class BusError(CommsError):
    pass


ZError = zenoh.ZError  # what opening a session raises (an endpoint taken, a refusing router)
_SOURCE_LOCATION = re.compile(r"\s+at /\S+\.rs:\d+\.?")


def error_text(exc: Exception) -> str:
    """A Zenoh error as one line for a user: without the Rust source locations it carries."""
    text = _SOURCE_LOCATION.sub("", str(exc).splitlines()[0] if str(exc) else repr(exc))
    return text.replace(".]", "]").strip()


@dataclass(frozen=True)
class BusConfig:
    """How one process joins the bus.

    ``listen``/``connect`` are Zenoh endpoints such as ``tcp/127.0.0.1:7447``.
    ``mode`` is ``router`` for the launcher and ``client`` (or ``peer``) for
    the nodes that connect to it. Set ``connect`` to a remote router to scale out.
    """

    prefix: str
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    lease_s: float = 10.0
    gossip: bool = False
    tls: tuple[str, str, str] | None = None  # (CA, certificate, key) PEM paths: mutual TLS
    #: the router's Zenoh ``access_control`` section as JSON (`ground.live.access`), or "";
    #: the launcher's router only, so it is not part of what nodes are given
    access_control: str = ""

    def to_json(self) -> str:
        return json.dumps({
            "prefix": self.prefix, "mode": self.mode, "listen": list(self.listen),
            "connect": list(self.connect), "lease_s": self.lease_s, "gossip": self.gossip,
            "tls": None if self.tls is None else list(self.tls)})

    def to_args(self) -> list[str]:
        return ["--bus", self.to_json()]

    @staticmethod
    def from_json(text: str) -> BusConfig:
        raw = json.loads(text)
        tls = raw.get("tls")
        return BusConfig(
            prefix=raw["prefix"], mode=raw.get("mode", "peer"),
            listen=tuple(raw.get("listen", ())), connect=tuple(raw.get("connect", ())),
            lease_s=float(raw.get("lease_s", 10.0)), gossip=bool(raw.get("gossip", False)),
            tls=None if tls is None else (str(tls[0]), str(tls[1]), str(tls[2])),
        )


def zenoh_config(cfg: BusConfig) -> zenoh.Config:
    """The Zenoh configuration for ``cfg``: nothing listens beyond the endpoints named."""
    if cfg.mode not in ("peer", "router", "client"):
        raise BusError(f"bus mode: expected 'peer', 'router' or 'client', found {cfg.mode!r}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(cfg.mode))
    conf.insert_json5("listen/endpoints", json.dumps(list(cfg.listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(cfg.connect)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", json.dumps(cfg.gossip))
    conf.insert_json5("transport/link/tx/lease", str(int(cfg.lease_s * 1000)))
    # no shared-memory transport: our payloads are bytes over TCP, and a router's shared
    # memory holds counters for about 351 sessions ("No available SHM counters"): past
    # them it refused every new node (240 UAVs at one process each are 482 nodes)
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if cfg.tls is not None:  # mutual TLS: every party shows a certificate signed by the CA
        ca, cert, key = cfg.tls
        for name, value in (("root_ca_certificate", ca), ("listen_certificate", cert),
                            ("listen_private_key", key), ("connect_certificate", cert),
                            ("connect_private_key", key), ("enable_mtls", True)):
            conf.insert_json5(f"transport/link/tls/{name}", json.dumps(value))
    if cfg.access_control:
        conf.insert_json5("access_control", cfg.access_control)
    return conf


class Publisher:
    """``put(payload, attachment=None)`` on one key. The bus's put function is the
    attribute itself, not wrapped in a method: nodes put several times per tick."""

    def __init__(self, put: Callable[..., None]) -> None:
        self.put = put


class SampleQueue:
    """The samples a queued subscription holds, taken in arrival order with `drain`.

    Zenoh's network thread fills the queue in the order it receives samples,
    so a consumer that drains after it saw a later message from the same
    sender (an ack) is sure to find everything sent before it.
    """

    def __init__(self, subscriber) -> None:
        self._sub = subscriber

    def drain(self) -> list[tuple[str, bytes, bytes | None]]:
        out = []
        while (sample := self._sub.try_recv()) is not None:
            att = sample.attachment
            out.append((str(sample.key_expr), sample.payload.to_bytes(),
                        None if att is None else att.to_bytes()))
        return out


class ZenohBus:
    """One Zenoh session; publishers are reliable with congestion control BLOCK."""

    def __init__(self, cfg: BusConfig) -> None:
        self.cfg = cfg
        self._session: zenoh.Session | None = None
        self._keep: list[object] = []
        self._tokens: dict[str, object] = {}  # liveliness tokens by key

    def __enter__(self) -> ZenohBus:
        self._session = zenoh.open(zenoh_config(self.cfg))
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise BusError("the bus is not open: use it inside `with`")
        return self._session

    def publisher(self, key: str) -> Publisher:
        pub = self.session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self._keep.append(pub)

        def put(payload: bytes, attachment: bytes | None = None) -> None:
            if attachment is None:
                pub.put(payload)
            else:
                pub.put(payload, attachment=attachment)

        return Publisher(put)

    def subscribe(self, key_expr: str, callback: Callback, *, direct: bool = False) -> None:
        """``callback(key, payload, attachment)`` for every sample on ``key_expr``.

        By default zenoh-python runs a subscriber's Python callback on a Python thread of
        its own, one per subscription, woken for every sample. ``direct`` runs it on
        Zenoh's receive thread instead: no thread hand-off, but that thread (and every
        sample behind it on the link) waits while the callback runs and while it waits
        for the GIL. Only for callbacks that are short and never block, in a process
        whose other threads do not hold the GIL while samples come (a node's inputs,
        which come between its steps); never in the router's process, whose receive
        threads carry everyone's traffic. Measured at N = 64 (bench_fullstack,
        alternating): the comms node, with 128 inputs a tick, 9.6 -> 6.8-7.4 ms of CPU
        a tick.
        """
        def on_sample(sample: zenoh.Sample) -> None:
            att = sample.attachment
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes(),
                         None if att is None else att.to_bytes())
            except Exception:  # a callback must never take the Zenoh thread down
                log.exception("subscriber callback for %s failed", key_expr)

        handler = zenoh.handlers.Callback(on_sample, indirect=False) if direct else on_sample
        self._keep.append(self.session.declare_subscriber(key_expr, handler))

    def subscribe_queue(self, key_expr: str, capacity: int = 1 << 20) -> SampleQueue:
        """Samples on ``key_expr`` buffered in Zenoh (no Python callback per sample),
        for a consumer that drains them in batches; see `SampleQueue`. A full queue
        holds up the network thread, so ``capacity`` is generous."""
        sub = self.session.declare_subscriber(key_expr, zenoh.handlers.FifoChannel(capacity))
        self._keep.append(sub)
        return SampleQueue(sub)

    def declare_token(self, key: str) -> None:
        self._tokens[key] = self.session.liveliness().declare_token(key)

    def drop_token(self, key: str) -> None:
        """Withdraw a token (a pod's member that ended); the others stay."""
        token = self._tokens.pop(key, None)
        if token is not None:
            token.undeclare()

    def subscribe_liveliness(self, key_expr: str, callback: LivelinessCallback) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception:
                log.exception("liveliness callback for %s failed", key_expr)

        self._keep.append(
            self.session.liveliness().declare_subscriber(key_expr, on_sample, history=True)
        )

    def close(self) -> None:
        """Close the session. Closing waits on every link; one to a peer that went silent
        (a lost host) times out after about 10 s in Zenoh 1.10 (eclipse-zenoh/zenoh#2675):
        that is logged, not raised, so the caller still writes what it has."""
        if self._session is not None:
            self._keep.clear()
            self._tokens.clear()
            session, self._session = self._session, None
            try:
                session.close()
            except zenoh.ZError as exc:
                log.warning("the Zenoh session did not close cleanly: %s", str(exc).split("!")[0])


@dataclass
class MemoryQueue:
    """`SampleQueue` of the `MemoryBus`."""

    items: list[tuple[str, bytes, bytes | None]] = field(default_factory=list)

    def drain(self) -> list[tuple[str, bytes, bytes | None]]:
        out, self.items = self.items, []
        return out


def key_matches(expr: str, key: str) -> bool:
    """Zenoh key-expression matching for ``*`` (one chunk) and ``**`` (any chunks)."""
    return _match(expr.split("/"), key.split("/"))


def _match(expr: list[str], key: list[str]) -> bool:
    if not expr:
        return not key
    head, rest = expr[0], expr[1:]
    if head == "**":
        return any(_match(rest, key[i:]) for i in range(len(key) + 1))
    if not key:
        return False
    return (head == "*" or head == key[0]) and _match(rest, key[1:])


@dataclass
class MemoryBus:
    """Synchronous in-process bus for unit tests: ``put`` calls matching callbacks at once."""

    subscribers: list[tuple[str, Callback]] = field(default_factory=list)
    liveliness: list[tuple[str, LivelinessCallback]] = field(default_factory=list)
    tokens: set[str] = field(default_factory=set)
    log: list[tuple[str, bytes, bytes | None]] = field(default_factory=list)
    _lock: threading.RLock = field(default_factory=threading.RLock)

    def __enter__(self) -> MemoryBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def publisher(self, key: str) -> Publisher:
        return Publisher(lambda payload, attachment=None: self.put(key, payload, attachment))

    def put(self, key: str, payload: bytes, attachment: bytes | None = None) -> None:
        with self._lock:
            self.log.append((key, payload, attachment))
            targets = [cb for expr, cb in self.subscribers if key_matches(expr, key)]
        for cb in targets:
            cb(key, payload, attachment)

    def subscribe(self, key_expr: str, callback: Callback, *, direct: bool = False) -> None:
        """Every callback here is direct: it runs in the publisher's ``put``."""
        with self._lock:
            self.subscribers.append((key_expr, callback))

    def subscribe_queue(self, key_expr: str, capacity: int = 1 << 20) -> MemoryQueue:
        queue = MemoryQueue()
        self.subscribe(key_expr, lambda k, p, a: queue.items.append((k, p, a)))
        return queue

    def declare_token(self, key: str) -> None:
        with self._lock:
            self.tokens.add(key)
            targets = [cb for expr, cb in self.liveliness if key_matches(expr, key)]
        for cb in targets:
            cb(key, True)

    def drop_token(self, key: str) -> None:
        with self._lock:
            self.tokens.discard(key)
            targets = [cb for expr, cb in self.liveliness if key_matches(expr, key)]
        for cb in targets:
            cb(key, False)

    def subscribe_liveliness(self, key_expr: str, callback: LivelinessCallback) -> None:
        with self._lock:
            self.liveliness.append((key_expr, callback))
            present = [t for t in self.tokens if key_matches(key_expr, t)]
        for token in sorted(present):
            callback(token, True)

    def close(self) -> None:
        with self._lock:
            self.subscribers.clear()
            self.liveliness.clear()
