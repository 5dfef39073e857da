"""Zenoh sessions and the :class:`Bus` every loadcam process talks through.

``open_session(bus_cfg)`` opens a Zenoh *peer* from the config's ``bus`` section:

* the optional ``bus.zenoh_config`` JSON5 file is loaded first (TLS, auth, ACL from the
  deployment set-up); loadcam then sets the mode, adds its ``listen`` / ``ground_listen`` /
  ``connect`` endpoints to the file's and switches multicast scouting on or off;
* ``connect`` endpoints are retried forever in the background (Zenoh's default for peers,
  kept), so start order never matters;
* when a ``listen`` endpoint is already taken (a second loadcam process on the same host with
  the same config), the session listens on an ephemeral port of the same protocol and host
  instead and *connects* to the taken endpoint. Zenoh peers do not route for each other, but
  gossip makes them connect directly to each other's listeners, so any number of processes
  form a full mesh whatever order they start in, and a restarted first process takes its
  endpoint back while the others reconnect.

:class:`Bus` wraps a session for one vehicle id. Zenoh callbacks only hand data over: they
decode and validate the message (``topics.decode``) and put it into a :class:`LatestSlot` or a
bounded :class:`MessageQueue`; bad messages are dropped and counted by reason in
:attr:`Bus.counters`. Everything else runs in the caller's threads.

Inbound work is bounded before any decoding, so a flood costs the receiving process little
(issue 7): a subscription to an on-demand topic (rate 0 in the topic table: ``control/*``
commands, ``config/detect``) takes at most ``bus.command_rate_hz`` messages/s with bursts of
``bus.command_burst`` (:class:`TokenBucket`, checked first in the callback; the excess is
counted as ``rate_limited``), and a JSON message over ``bus.max_message_bytes`` is counted as
``too_big`` without being copied or decoded. Queries on a :meth:`Bus.queryable` of an
on-demand topic share the same limits (the excess is dropped unanswered).
"""

from __future__ import annotations

import argparse
import atexit
import collections
import contextlib
import json
import logging
import math
import re
import threading
import weakref
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import zenoh

from loadcam.bus import topics
from loadcam.config import BusConfig, Config, ConfigError, replace_section
from loadcam.schema import Message
from loadcam.timing import now_ns

_log = logging.getLogger("loadcam.bus")

ENDPOINT_RE = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/(.+)$")
_IN_USE_RE = re.compile(r"bound to (\S+?):\s*\[", re.IGNORECASE)

# Retry quickly at first, then every 2 s: a peer that starts later is found within ~2 s.
_CONNECT_RETRY = {"period_init_ms": 250, "period_max_ms": 2000, "period_increase_factor": 2}


_BUS_DEFAULTS = BusConfig()
_ZENOH_DEFAULT_QUEUE = 2
_TX_QUEUE_SLOTS = 16


class BusError(ConfigError):
    """The bus cannot be opened as configured (bad endpoint, unreadable Zenoh config, ...)."""


# --------------------------------------------------------------------------- sessions


def check_endpoint(endpoint: str) -> str:
    """``proto/host:port`` (e.g. ``tcp/127.0.0.1:7447``); raises BusError with the reason."""
    m = ENDPOINT_RE.match(endpoint)
    if not m or (m.group(1) != "unixsock-stream" and ":" not in m.group(2)):
        raise BusError(
            f"bad Zenoh endpoint {endpoint!r}: expected PROTO/HOST:PORT, e.g. tcp/127.0.0.1:7447"
        )
    return endpoint


def _ephemeral(endpoint: str) -> str:
    """The same protocol and host with port 0 (the OS picks a free port)."""
    base, _, _port = endpoint.partition("#")[0].rpartition(":")
    return f"{base}:0"


def _dedupe(items: Iterable[str]) -> list[str]:
    out: list[str] = []
    for item in items:
        if item not in out:
            out.append(item)
    return out


def _file_endpoints(conf: zenoh.Config, path: str, mode: str) -> list[str]:
    """Endpoints a Zenoh config file set: a list, or a per-mode mapping ``{peer: [...]}``."""
    try:
        value = json.loads(conf.get_json(path))
        default = json.loads(zenoh.Config().get_json(path))
    except (zenoh.ZError, ValueError, TypeError):
        return []
    if value == default:
        return []  # not set by the file (Zenoh's own default would listen on every interface)
    if isinstance(value, dict):
        value = value.get(mode, [])
    if isinstance(value, list):
        return [str(v) for v in value]
    return []


def build_config(
    bus_cfg: BusConfig,
    *,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    zenoh_config_path: str | Path | None = None,
) -> tuple[zenoh.Config, list[str], list[str]]:
    """The Zenoh config for a loadcam peer plus the listen and connect endpoint lists it uses.

    ``listen`` / ``connect`` override ``bus.listen`` / ``bus.connect`` (``bus.ground_listen`` is
    always added); ``zenoh_config_path`` overrides ``bus.zenoh_config``."""
    path = str(zenoh_config_path) if zenoh_config_path is not None else bus_cfg.zenoh_config
    if path:
        if not Path(path).is_file():
            raise BusError(f"Zenoh config file {path!r} does not exist")
        try:
            conf = zenoh.Config.from_file(path)
        except zenoh.ZError as exc:
            raise BusError(f"Zenoh config file {path!r} is not valid: {_first_line(exc)}") from exc
    else:
        conf = zenoh.Config()
    listen_eps = _dedupe(
        [
            *(_file_endpoints(conf, "listen/endpoints", bus_cfg.mode) if path else []),
            *(bus_cfg.listen if listen is None else listen),
            *bus_cfg.ground_listen,
        ]
    )
    connect_eps = _dedupe(
        [
            *(_file_endpoints(conf, "connect/endpoints", bus_cfg.mode) if path else []),
            *(bus_cfg.connect if connect is None else connect),
        ]
    )
    for ep in (*listen_eps, *connect_eps):
        check_endpoint(ep)
    _apply(conf, bus_cfg.mode, listen_eps, connect_eps, bus_cfg.multicast_scouting)
    return conf, listen_eps, connect_eps


def _apply(
    conf: zenoh.Config, mode: str, listen: list[str], connect: list[str], multicast: bool
) -> None:
    try:
        conf.insert_json5("mode", json.dumps(mode))
        conf.insert_json5("listen/endpoints", json.dumps(listen))
        conf.insert_json5("connect/endpoints", json.dumps(connect))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(multicast))
        conf.insert_json5("connect/retry", json.dumps(_CONNECT_RETRY))
        # Express (unbatched) messages take one queue slot each: Zenoh's default of 2 slots
        # drops a frame's load message whenever the send thread is late by two messages.
        size_key = "transport/link/tx/queue/size/data"
        if json.loads(conf.get_json(size_key)) == _ZENOH_DEFAULT_QUEUE:
            conf.insert_json5(size_key, str(_TX_QUEUE_SLOTS))
    except zenoh.ZError as exc:
        raise BusError(f"cannot build the Zenoh config: {_first_line(exc)}") from exc


_RUST_AT_RE = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")
_PEST_WHERE_RE = re.compile(r"^\s*-->\s*(\d+):(\d+)")


def _first_line(exc: BaseException) -> str:
    """Zenoh's error as one line for a user: without the Rust source paths it ends in and,
    for a JSON5 syntax error (several lines, the position first), as "line L, column C: what"."""
    text = _RUST_AT_RE.sub("", str(exc)).strip()
    lines = [x for x in text.splitlines() if x.strip()]
    if not lines:
        return type(exc).__name__
    where = _PEST_WHERE_RE.match(lines[0])
    if where:
        what = next((x.strip(" =") for x in lines if x.strip().startswith("=")), "syntax error")
        return f"line {where.group(1)}, column {where.group(2)}: {what}"
    return lines[0]


def open_session(
    bus_cfg: BusConfig,
    *,
    listen: Sequence[str] | None = None,
    connect: Sequence[str] | None = None,
    zenoh_config_path: str | Path | None = None,
) -> zenoh.Session:
    """Open a Zenoh peer session as configured (see the module docstring)."""
    conf, listen_eps, connect_eps = build_config(
        bus_cfg, listen=listen, connect=connect, zenoh_config_path=zenoh_config_path
    )
    taken: list[str] = []
    for _attempt in range(len(listen_eps) + 1):
        try:
            return zenoh.open(conf)
        except zenoh.ZError as exc:
            message = str(exc)
            if "in use" not in message.lower():
                raise BusError(f"cannot open the Zenoh session: {_first_line(exc)}") from exc
            busy = _taken_endpoint(message, listen_eps, taken)
            if busy is None:
                raise BusError(f"cannot open the Zenoh session: {_first_line(exc)}") from exc
            # Someone on this host listens there already: join them instead.
            _log.info("bus: %s is taken (another loadcam process?): joining it", busy)
            taken.append(busy)
            listen_eps = [_ephemeral(ep) if ep == busy else ep for ep in listen_eps]
            connect_eps = _dedupe([*connect_eps, busy])
            _apply(conf, bus_cfg.mode, listen_eps, connect_eps, bus_cfg.multicast_scouting)
    raise BusError(f"cannot open the Zenoh session: every listen endpoint is taken ({taken})")


def _taken_endpoint(message: str, listen_eps: list[str], taken: list[str]) -> str | None:
    m = _IN_USE_RE.search(message)
    named = m.group(1) if m else ""
    for ep in listen_eps:
        if ep in taken or ep.endswith(":0"):
            continue
        if not named or ep.split("#")[0] == named:
            return ep
    return None


# --------------------------------------------------------------------------- counters


class TokenBucket:
    """At most ``rate_hz`` events/s on average, ``burst`` back to back (thread-safe)."""

    def __init__(self, rate_hz: float, burst: int) -> None:
        if not rate_hz > 0 or burst < 1:
            raise ValueError(f"token bucket needs rate > 0 and burst >= 1, got {rate_hz}, {burst}")
        self.rate_per_ns = rate_hz / 1e9
        self.burst = float(burst)
        self._tokens = float(burst)
        self._t = now_ns()
        self._lock = threading.Lock()

    def take(self, now: int | None = None) -> bool:
        """True (one token taken) or False (over the rate: drop the event)."""
        t = now_ns() if now is None else now
        with self._lock:
            tokens = self._tokens + (t - self._t) * self.rate_per_ns
            self._t = t
            if tokens >= 1.0:
                self._tokens = min(self.burst, tokens) - 1.0
                return True
            self._tokens = tokens
            return False


class Counters:
    """Thread-safe message counters: ``rx`` (accepted), ``tx``, and drops by reason."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.rx = 0
        self.tx = 0
        self.dropped: dict[str, int] = {}
        self.last_error = ""

    def received(self) -> None:
        with self._lock:
            self.rx += 1

    def sent(self) -> None:
        with self._lock:
            self.tx += 1

    def drop(self, reason: str, detail: str = "") -> None:
        with self._lock:
            self.dropped[reason] = self.dropped.get(reason, 0) + 1
            if not detail:
                self.last_error = reason
            elif detail.startswith(reason):
                self.last_error = detail
            else:
                self.last_error = f"{reason}: {detail}"

    def dropped_total(self) -> int:
        with self._lock:
            return sum(self.dropped.values())

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            return {
                "rx": self.rx,
                "tx": self.tx,
                "dropped": dict(self.dropped),
                "last_error": self.last_error,
            }


# --------------------------------------------------------------------------- receiving


@dataclass(frozen=True)
class Received:
    """One message as it arrived: its key, vehicle id, topic and receive time
    (CLOCK_MONOTONIC ns); ``msg`` (the topic's :mod:`loadcam.schema` type) for JSON topics,
    ``payload``/``attachment`` for binary."""

    key: str
    vehicle_id: str
    topic: str
    t_rx_ns: int
    msg: Any = None
    payload: bytes | None = None
    attachment: bytes | None = None


class LatestSlot:
    """The newest message of one topic, with its receive time (thread-safe).

    ``is_stale()`` compares the age with the topic table's rate (3 periods by default), so
    every consumer judges freshness the same way."""

    def __init__(
        self, topic: str, *, stale_periods: float = 3.0, rate_hz: float | None = None
    ) -> None:
        self.topic = topic
        rate = topics.TOPICS[topic].rate_hz if rate_hz is None else rate_hz
        self.stale_after_s = math.inf if rate <= 0 else stale_periods / rate
        self._cond = threading.Condition()
        self._item: Received | None = None
        self.count = 0

    def put(self, item: Received) -> None:
        with self._cond:
            self._item = item
            self.count += 1
            self._cond.notify_all()

    def get(self) -> Any:
        """The newest decoded message, or None when nothing arrived yet."""
        with self._cond:
            return None if self._item is None else self._item.msg

    def get_received(self) -> Received | None:
        with self._cond:
            return self._item

    def age_s(self, now: int | None = None) -> float:
        """Seconds since the newest message was received (inf when none)."""
        with self._cond:
            item = self._item
        if item is None:
            return float("inf")
        return ((now_ns() if now is None else now) - item.t_rx_ns) / 1e9

    def is_stale(self, now: int | None = None) -> bool:
        return self.age_s(now) > self.stale_after_s

    def wait(self, timeout_s: float, *, newer_than: int = 0) -> Received | None:
        """Block until the slot holds a message with count > ``newer_than`` (or timeout)."""
        with self._cond:
            self._cond.wait_for(lambda: self.count > newer_than, timeout=timeout_s)
            return self._item if self.count > newer_than else None


class MessageQueue:
    """A bounded FIFO of :class:`Received`; when full, the oldest item is dropped and
    counted as ``queue_full`` (newer data matters more than older)."""

    def __init__(self, maxsize: int, counters: Counters) -> None:
        if maxsize < 1:
            raise ValueError(f"queue maxsize must be >= 1, got {maxsize}")
        self._items: collections.deque[Received] = collections.deque()
        self._maxsize = maxsize
        self._cond = threading.Condition()
        self._counters = counters

    def put(self, item: Received) -> None:
        with self._cond:
            if len(self._items) >= self._maxsize:
                self._items.popleft()
                self._counters.drop("queue_full", f"{item.topic} queue of {self._maxsize}")
            self._items.append(item)
            self._cond.notify()

    def get(self, timeout_s: float | None = None) -> Received | None:
        """The oldest item, waiting up to ``timeout_s`` (None: forever); None on timeout."""
        with self._cond:
            if not self._cond.wait_for(lambda: bool(self._items), timeout=timeout_s):
                return None
            return self._items.popleft()

    def get_nowait(self) -> Received | None:
        with self._cond:
            return self._items.popleft() if self._items else None

    def drain(self) -> list[Received]:
        with self._cond:
            items = list(self._items)
            self._items.clear()
            return items

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)


# --------------------------------------------------------------------------- the bus


@dataclass(frozen=True)
class _Sink:
    slot: LatestSlot | None = None
    queue: MessageQueue | None = None
    callback: Callable[[Received], None] | None = None

    def deliver(self, item: Received) -> None:
        if self.slot is not None:
            self.slot.put(item)
        if self.queue is not None:
            self.queue.put(item)
        if self.callback is not None:
            self.callback(item)


class MatchingFlag:
    """Whether anyone subscribes to a publisher's key right now (Zenoh matching status)."""

    def __init__(self) -> None:
        self._event = threading.Event()

    def set(self, matching: bool) -> None:
        if matching:
            self._event.set()
        else:
            self._event.clear()

    def __bool__(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout_s: float) -> bool:
        return self._event.wait(timeout_s)


def _direct(fn: Callable[[Any], None]) -> Any:
    """Run a (hand-over only) callback in Zenoh's own receive thread: no extra thread hop,
    and no non-daemon Python thread that would keep the interpreter from exiting."""
    return zenoh.handlers.Callback(fn, indirect=False)


# Buses still open at interpreter exit are closed first: a Zenoh subscriber with a Python
# callback that is still declared when the interpreter finalises makes the process hang.
_OPEN_BUSES: weakref.WeakSet[Bus] = weakref.WeakSet()


@atexit.register
def _close_open_buses() -> None:
    for bus in list(_OPEN_BUSES):
        bus.close()


class Bus:
    """A Zenoh session used by one loadcam process for one vehicle id.

    Publishing: :meth:`publish` (JSON topics, through ``topics.encode``) and :meth:`put_raw`
    (binary payloads); declared publishers are cached per key. On-demand topics (rate 0:
    ``control/*`` commands, ``config/detect``) block under congestion instead of dropping;
    streams drop. Receiving: :meth:`latest`,
    :meth:`queue`, :meth:`subscribe_pattern`. Query/reply: :meth:`queryable`, :meth:`get`.
    """

    def __init__(
        self,
        session: zenoh.Session,
        vehicle_id: str,
        *,
        own_session: bool = True,
        command_rate_hz: float = _BUS_DEFAULTS.command_rate_hz,
        rates: dict[str, float] | None = None,
        command_burst: int = _BUS_DEFAULTS.command_burst,
        max_message_bytes: int = _BUS_DEFAULTS.max_message_bytes,
    ) -> None:
        if not topics.VEHICLE_ID_RE.match(vehicle_id):
            raise BusError(f"vehicle id must match [a-z0-9_-]+, got {vehicle_id!r}")
        if not command_rate_hz > 0 or command_burst < 1 or max_message_bytes < 1:
            raise BusError(
                f"bus limits must be positive, got command_rate_hz={command_rate_hz}, "
                f"command_burst={command_burst}, max_message_bytes={max_message_bytes}"
            )
        self.session = session
        self.vehicle_id = vehicle_id
        self.counters = Counters()
        self.command_rate_hz = float(command_rate_hz)
        self.rates: dict[str, float] = dict(rates or {})  # expected topic rates (topics.rates)
        self.command_burst = int(command_burst)
        self.max_message_bytes = int(max_message_bytes)
        self._own_session = own_session
        self._lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._matching: dict[str, MatchingFlag] = {}
        self._declared: list[Any] = []
        self._closed = False
        _OPEN_BUSES.add(self)

    # ---- publishing

    def key(self, topic: str, vehicle_id: str | None = None) -> str:
        return topics.key_for(vehicle_id or self.vehicle_id, topic)

    def publisher(self, topic: str, vehicle_id: str | None = None) -> zenoh.Publisher:
        """The cached publisher for a topic (declared on first use)."""
        key = self.key(topic, vehicle_id)
        with self._lock:
            self._check_open()
            pub = self._publishers.get(key)
            if pub is None:
                spec = topics.TOPICS[topic]
                command = spec.json and spec.rate_hz == 0
                pub = self.session.declare_publisher(
                    key,
                    encoding="application/json" if spec.json else None,
                    # Small, latency-sensitive JSON messages go out at once; frames batch.
                    express=spec.json,
                    # On-demand commands (mode, arm, setpoint, config) wait for room rather
                    # than vanish under congestion; streams drop (the next one is newer).
                    congestion_control=zenoh.CongestionControl.BLOCK
                    if command
                    else zenoh.CongestionControl.DROP,
                )
                self._publishers[key] = pub
            return pub

    def publish(
        self,
        topic: str,
        fields: Message | dict[str, Any],
        *,
        vehicle_id: str | None = None,
        t_ns: int | None = None,
    ) -> bytes:
        """Encode (``topics.encode``: a typed message, or fields checked into one; refuses
        NaN) and publish; returns the payload sent, byte for byte."""
        payload = topics.encode(topic, fields, t_ns=t_ns)
        self.publisher(topic, vehicle_id).put(payload)
        self.counters.sent()
        return payload

    def put_raw(
        self,
        topic: str,
        payload: bytes,
        attachment: bytes | None = None,
        *,
        vehicle_id: str | None = None,
        encoding: str | None = None,
    ) -> None:
        """Publish bytes as they are (preview JPEG, camera frames, tests of bad input)."""
        pub = self.publisher(topic, vehicle_id)
        pub.put(payload, attachment=attachment, encoding=encoding)
        self.counters.sent()

    def matching(self, topic: str, vehicle_id: str | None = None) -> MatchingFlag:
        """A flag that is true while some subscriber matches this topic's publisher."""
        key = self.key(topic, vehicle_id)
        pub = self.publisher(topic, vehicle_id)
        with self._lock:
            flag = self._matching.get(key)
            if flag is None:
                flag = MatchingFlag()
                listener = pub.declare_matching_listener(_direct(lambda s: flag.set(s.matching)))
                status = pub.matching_status  # a MatchingStatus at run time (the stub says bool)
                flag.set(bool(getattr(status, "matching", status)))
                self._matching[key] = flag
                self._declared.append(listener)
            return flag

    # ---- receiving

    def _bucket(self, topic: str | None) -> TokenBucket | None:
        """A fresh token bucket for a subscription to an on-demand topic, else None."""
        spec = topics.TOPICS[topic] if topic is not None else None
        if spec is None or not spec.json or spec.rate_hz > 0:
            return None  # streams, binary topics (previews) and pattern subscriptions
        return TokenBucket(self.command_rate_hz, self.command_burst)

    def _subscribe(self, key_expr: str, sink: _Sink, fixed_topic: str | None) -> None:
        counters = self.counters
        bucket = self._bucket(fixed_topic)
        take = bucket.take if bucket is not None else None
        # Binary topics (camera frames, previews) have their own limits downstream.
        max_bytes = (
            self.max_message_bytes
            if fixed_topic is None or topics.TOPICS[fixed_topic].json
            else None
        )
        limited = f"{key_expr}: over {self.command_rate_hz:g} msg/s"
        too_big = f"{key_expr}: over {self.max_message_bytes} bytes"

        def on_sample(sample: zenoh.Sample) -> None:
            # Cheapest checks first, before the payload is copied or decoded (issue 7).
            if take is not None and not take():
                counters.drop("rate_limited", limited)
                return
            if (
                max_bytes is not None
                and len(sample.payload) > max_bytes
                and (fixed_topic is not None or _is_json_key(str(sample.key_expr)))
            ):
                counters.drop("too_big", too_big)
                return
            item = _receive(sample, fixed_topic, counters)
            if item is not None:
                sink.deliver(item)

        with self._lock:
            self._check_open()
            self._declared.append(self.session.declare_subscriber(key_expr, _direct(on_sample)))

    def latest(self, topic: str, vehicle_id: str | None = None) -> LatestSlot:
        """A slot holding the newest valid message of ``topic`` (this vehicle by default)."""
        slot = LatestSlot(topic, rate_hz=self.rates.get(topic))
        self._subscribe(self.key(topic, vehicle_id), _Sink(slot=slot), topic)
        return slot

    def on(
        self, topic: str, callback: Callable[[Received], None], vehicle_id: str | None = None
    ) -> None:
        """Call ``callback`` with every valid message of ``topic``; it runs in Zenoh's receive
        thread, so it must only hand data over (append to a history, set a slot)."""
        self._subscribe(self.key(topic, vehicle_id), _Sink(callback=callback), topic)

    def queue(self, topic: str, maxsize: int = 64, vehicle_id: str | None = None) -> MessageQueue:
        """A bounded queue of every valid message of ``topic`` (oldest dropped when full)."""
        q = MessageQueue(maxsize, self.counters)
        self._subscribe(self.key(topic, vehicle_id), _Sink(queue=q), topic)
        return q

    def subscribe_pattern(
        self,
        pattern: str = f"{topics.PREFIX}/*/**",
        *,
        maxsize: int = 4096,
        callback: Callable[[Received], None] | None = None,
    ) -> MessageQueue:
        """Every valid message on keys matching ``pattern`` (default: all vehicles, all
        topics), for the monitor. ``callback``, if given, must only hand data over."""
        q = MessageQueue(maxsize, self.counters)
        self._subscribe(pattern, _Sink(queue=q, callback=callback), None)
        return q

    def subscribe_raw(self, key_expr: str, callback: Callable[[zenoh.Sample], None]) -> None:
        """A plain Zenoh subscriber (e.g. the camera-frame source); ``callback`` must only
        hand data over."""
        with self._lock:
            self._check_open()
            self._declared.append(self.session.declare_subscriber(key_expr, _direct(callback)))

    # ---- query / reply

    def queryable(self, topic: str, maxsize: int = 16) -> QueryInbox:
        """Serve queries on this vehicle's ``topic``: queries are queued (bounded; when full,
        the query is answered with an error at once) and answered by the caller's thread
        through :meth:`QueryInbox.poll`."""
        key = self.key(topic)
        inbox = QueryInbox(key, maxsize, self.counters, bucket=self._bucket(topic))
        with self._lock:
            self._check_open()
            self._declared.append(self.session.declare_queryable(key, _direct(inbox.hand_over)))
        return inbox

    def get(
        self,
        topic: str,
        payload: bytes | None = None,
        *,
        vehicle_id: str | None = None,
        timeout_s: float = 1.0,
    ) -> list[Any]:
        """Query ``topic`` and return every valid JSON reply (bad replies are counted)."""
        key = self.key(topic, vehicle_id)
        self._check_open()
        replies = self.session.get(key, payload=payload, timeout=timeout_s)
        out: list[Any] = []
        for reply in replies:
            sample = reply.ok
            if sample is None:
                err = reply.err
                detail = err.payload.to_string() if err is not None else "error reply"
                self.counters.drop("reply_error", detail)
                continue
            try:
                out.append(topics.decode(topic, sample.payload.to_bytes()))
            except topics.MessageError as exc:
                self.counters.drop(exc.reason, str(exc))
        return out

    # ---- closing

    def _check_open(self) -> None:
        if self._closed:
            raise BusError("the bus is closed")

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Undeclare everything and close the session (when this Bus opened it). Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            declared, self._declared = self._declared, []
            publishers, self._publishers = list(self._publishers.values()), {}
        for entity in [*declared, *publishers]:
            with contextlib.suppress(zenoh.ZError):  # already gone with its session
                entity.undeclare()
        if self._own_session:
            self.session.close()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _is_json_key(key: str) -> bool:
    """Whether a key names a JSON topic (unknown keys count as JSON: they are dropped anyway)."""
    topic = key.split("/", 2)[-1]
    spec = topics.TOPICS.get(topic)
    return spec is None or spec.json


def _receive(sample: zenoh.Sample, fixed_topic: str | None, counters: Counters) -> Received | None:
    """Turn a Zenoh sample into a :class:`Received`, or count why not (runs in the callback)."""
    key = str(sample.key_expr)
    try:
        vehicle_id, topic = topics.parse_key(key)
    except topics.MessageError as exc:
        counters.drop(exc.reason, str(exc))
        return None
    if fixed_topic is not None and topic != fixed_topic:
        counters.drop("unknown_topic", f"{key} on a {fixed_topic} subscription")
        return None
    if sample.kind != zenoh.SampleKind.PUT:
        counters.drop("delete", key)
        return None
    t_rx = now_ns()
    payload = sample.payload.to_bytes()
    attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
    if not topics.TOPICS[topic].json:
        counters.received()
        return Received(key, vehicle_id, topic, t_rx, None, payload, attachment)
    try:
        msg = topics.decode(topic, payload)
    except topics.MessageError as exc:
        counters.drop(exc.reason, str(exc))
        return None
    counters.received()
    return Received(key, vehicle_id, topic, t_rx, msg, None, attachment)


class QueryInbox:
    """Queries handed over by a queryable's callback, answered by :meth:`poll`."""

    def __init__(
        self, key: str, maxsize: int, counters: Counters, *, bucket: TokenBucket | None = None
    ) -> None:
        self.key = key
        self._queries: collections.deque[zenoh.Query] = collections.deque()
        self._maxsize = maxsize
        self._lock = threading.Lock()
        self._counters = counters
        self._bucket = bucket

    def hand_over(self, query: zenoh.Query) -> None:
        if self._bucket is not None and not self._bucket.take():
            # Over the rate: no reply at all (an error reply per query would cost as much as
            # answering); the querier sees its timeout.
            self._counters.drop("rate_limited", f"{self.key}: queries over the rate")
            query.drop()
            return
        with self._lock:
            if len(self._queries) < self._maxsize:
                self._queries.append(query)
                return
        self._counters.drop("query_queue_full", self.key)
        query.reply_err(b"busy: too many pending queries")
        query.drop()

    def poll(self, answer: Callable[[bytes | None], bytes]) -> int:
        """Answer every pending query with ``answer(payload) -> reply payload`` (raise
        ``topics.MessageError`` for an error reply); returns how many were answered."""
        n = 0
        while True:
            with self._lock:
                if not self._queries:
                    return n
                query = self._queries.popleft()
            payload = query.payload.to_bytes() if query.payload is not None else None
            try:
                query.reply(self.key, answer(payload), encoding="application/json")
            except topics.MessageError as exc:
                self._counters.drop(exc.reason, str(exc))
                query.reply_err(str(exc).encode())
            finally:
                query.drop()
            n += 1


# --------------------------------------------------------------------------- command line


def _endpoint_arg(value: str) -> list[str]:
    if value.strip().lower() in ("", "none"):
        return []
    try:
        return [check_endpoint(v.strip()) for v in value.split(",") if v.strip()]
    except BusError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


def _vehicle_arg(value: str) -> str:
    if not topics.VEHICLE_ID_RE.match(value):
        raise argparse.ArgumentTypeError(f"vehicle id must match [a-z0-9_-]+, got {value!r}")
    return value


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """``--listen``, ``--connect`` and ``--vehicle``, overriding the config (every process)."""
    g = parser.add_argument_group("bus (Zenoh)")
    g.add_argument(
        "--listen",
        type=_endpoint_arg,
        action="extend",
        metavar="ENDPOINTS",
        help="Zenoh endpoints to listen on, comma-separated or repeated, e.g. "
        "tcp/127.0.0.1:7447 ('none': do not listen); overrides bus.listen",
    )
    g.add_argument(
        "--connect",
        type=_endpoint_arg,
        action="extend",
        metavar="ENDPOINTS",
        help="Zenoh endpoints to connect to (retried until they answer); overrides bus.connect",
    )
    g.add_argument(
        "--vehicle",
        type=_vehicle_arg,
        metavar="ID",
        help="vehicle id used in the Zenoh keys; overrides vehicle.id",
    )


def config_from_args(cfg: Config, args: argparse.Namespace) -> Config:
    """``cfg`` with the ``--listen`` / ``--connect`` / ``--vehicle`` overrides applied."""
    bus: dict[str, Any] = {}
    if getattr(args, "listen", None) is not None:
        bus["listen"] = list(args.listen)
    if getattr(args, "connect", None) is not None:
        bus["connect"] = list(args.connect)
    if bus:
        cfg = replace_section(cfg, "bus", bus)
    if getattr(args, "vehicle", None):
        cfg = replace(cfg, vehicle=replace(cfg.vehicle, id=args.vehicle))
    return cfg


def open_bus(cfg: Config, args: argparse.Namespace | None = None) -> Bus:
    """Open the session for ``cfg`` (with command-line overrides) and wrap it in a Bus."""
    if args is not None:
        cfg = config_from_args(cfg, args)
    return Bus(
        open_session(cfg.bus),
        cfg.vehicle.id,
        command_rate_hz=cfg.bus.command_rate_hz,
        rates=topics.rates(cfg),
        command_burst=cfg.bus.command_burst,
        max_message_bytes=cfg.bus.max_message_bytes,
    )
