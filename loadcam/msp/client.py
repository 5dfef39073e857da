"""The MSP client a pilot can trust: every request has a timeout and bounded retries,
replies are matched by command, checksums are checked, the link reconnects with backoff,
and nothing but the :class:`~loadcam.msp.errors.MspError` family ever escapes.

    with MspClient("tcp://127.0.0.1:5761", timeout_s=0.1, retries=2) as fc:
        att = fc.attitude_loadcam()          # loadcam convention, rad
        msg = fc.cycle(RcCommand(throttle=1300, aux=(1800,)))   # SET_RAW_RC + ATTITUDE

Link states: ``up`` (open), ``down`` (lost; requests fail fast with :class:`MspLinkDown`
until the next reconnect attempt is due), ``reconnecting`` (an attempt is in progress).
Reconnection happens on the next use once the backoff has elapsed (doubling from
``reconnect_min_s`` to ``reconnect_max_s``). ``down_after`` requests in a row that time out
on an open port also count as a lost link (a silent or rebooted FC), so a control loop is
not held up by a full timeout on every call.
"""

from __future__ import annotations

import contextlib
import dataclasses
import threading
import time
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from loadcam.msp.codec import (
    DEFAULT_MAX_PAYLOAD,
    REJECT_REASONS,
    Direction,
    MspFrame,
    MspParser,
    request_bytes,
)
from loadcam.msp.errors import (
    MspDecodeError,
    MspError,
    MspErrorReply,
    MspLinkDown,
    MspTimeout,
    MspValueError,
)
from loadcam.msp.firmware import RawImuUnits, raw_imu_units
from loadcam.msp.messages import (
    Altitude,
    Analog,
    ApiVersion,
    Cmd,
    FcVariant,
    FcVersion,
    Motor,
    MspAttitude,
    RawGps,
    RawImu,
    Rc,
    RcCommand,
    SetRawRc,
    Status,
    attitude_from_msp,
    command_name,
    multiple_msp_replies,
    multiple_msp_request,
    parse_rcmap,
)
from loadcam.msp.transport import Transport, open_transport
from loadcam.types import Attitude

T = TypeVar("T")

COUNTER_NAMES = (
    "requests",
    "frames_tx",
    "frames_rx",
    "bytes_tx",
    "bytes_rx",
    "timeouts",
    "failed_requests",
    "reconnects",
    "link_losses",
    "error_replies",
    "unexpected",
    "decode_errors",
    *REJECT_REASONS,
)


class MspClient:
    """Request/response MSP over any :class:`~loadcam.msp.transport.Transport` (or URL).

    Thread-safe: one request (or control cycle) is on the wire at a time.
    """

    def __init__(
        self,
        link: str | Transport,
        timeout_s: float = 0.1,
        retries: int = 2,
        *,
        rcmap: str = "AETR",
        version: int = 1,
        reconnect_min_s: float = 0.1,
        reconnect_max_s: float = 2.0,
        down_after: int = 3,
        max_payload: int = DEFAULT_MAX_PAYLOAD,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if timeout_s <= 0:
            raise MspError(f"timeout_s must be > 0, got {timeout_s}")
        if retries < 0:
            raise MspError(f"retries must be >= 0, got {retries}")
        if version not in (1, 2):
            raise MspError(f"MSP version must be 1 or 2, got {version}")
        parse_rcmap(rcmap)
        self.transport: Transport = (
            open_transport(link, connect_timeout_s=min(1.0, timeout_s * (retries + 1)))
            if isinstance(link, str)
            else link
        )
        self.timeout_s = timeout_s
        self.retries = retries
        self.rcmap = rcmap
        self.version = version
        self.reconnect_min_s = reconnect_min_s
        self.reconnect_max_s = reconnect_max_s
        self.down_after = down_after
        self._clock = clock
        self._lock = threading.RLock()
        self._parser = MspParser(max_payload)
        self._queue: list[MspFrame] = []
        self._counts = dict.fromkeys(COUNTER_NAMES, 0)
        self._state = "down"
        self._ever_up = False
        self._backoff_s = reconnect_min_s
        self._next_attempt = clock()
        self._last_error = "not opened yet"
        self._silent_requests = 0
        self._closed = False
        self._api: ApiVersion | None = None  # asked once per link-up, for firmware facts
        self._variant: FcVariant | None = None
        self._multiple: bool | None = None  # does the FC answer MSP_MULTIPLE_MSP?
        # Start order never matters: a link that cannot open yet is retried on use.
        with self._lock, contextlib.suppress(MspLinkDown):
            self._ensure_link()

    # ------------------------------------------------------------------ state

    @property
    def name(self) -> str:
        return self.transport.name

    @property
    def link_state(self) -> str:
        return self._state

    @property
    def last_error(self) -> str:
        return self._last_error

    @property
    def counters(self) -> dict[str, int]:
        """Cumulative counters: frames and bytes each way, timeouts, reconnects, error
        replies, replies to other commands (``unexpected``) and every parser rejection."""
        out = dict(self._counts)
        for reason in REJECT_REASONS:
            out[reason] = self._parser.counters[reason]
        return out

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._state = "down"
            self._last_error = "closed"
            self.transport.close()

    def __enter__(self) -> MspClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ link

    def _ensure_link(self) -> None:
        if self._state == "up":
            return
        if self._closed:
            raise MspLinkDown(f"MSP link to {self.name} is closed")
        now = self._clock()
        if now < self._next_attempt:
            raise MspLinkDown(
                f"MSP link to {self.name} is down ({self._last_error}); "
                f"next reconnect in {self._next_attempt - now:.2f} s"
            )
        self._state = "reconnecting"
        try:
            self.transport.open()
        except MspLinkDown as exc:
            self._mark_down(str(exc))
            raise MspLinkDown(f"MSP link to {self.name} is down: {exc}") from None
        self._parser.reset()
        self._queue.clear()
        self._silent_requests = 0
        self._api = None  # the FC may have been re-flashed while the link was down
        self._variant = None
        self._multiple = None
        if self._ever_up:
            self._counts["reconnects"] += 1
        self._ever_up = True
        self._state = "up"
        self._backoff_s = self.reconnect_min_s

    def _mark_down(self, reason: str) -> None:
        if self._state == "up":
            self._counts["link_losses"] += 1
        self.transport.close()
        self._state = "down"
        self._last_error = reason
        self._next_attempt = self._clock() + self._backoff_s
        self._backoff_s = min(self.reconnect_max_s, self._backoff_s * 2.0)

    def _write(self, data: bytes, frames: int) -> None:
        try:
            self.transport.write(data)
        except MspLinkDown as exc:
            self._mark_down(str(exc))
            raise MspLinkDown(f"MSP link to {self.name} lost: {exc}") from None
        self._counts["frames_tx"] += frames
        self._counts["bytes_tx"] += len(data)

    def _read_into_queue(self, timeout_s: float) -> None:
        try:
            data = self.transport.read(timeout_s)
        except MspLinkDown as exc:
            self._mark_down(str(exc))
            raise MspLinkDown(f"MSP link to {self.name} lost: {exc}") from None
        if data:
            self._counts["bytes_rx"] += len(data)
            frames = self._parser.feed(data)
            self._counts["frames_rx"] += len(frames)
            self._queue.extend(frames)

    def _drain(self) -> None:
        """Discard replies that arrived late (after an earlier timeout), so a reply is never
        taken for the answer to a newer request."""
        self._read_into_queue(0.0)
        if self._queue:
            self._counts["unexpected"] += len(self._queue)
            self._queue.clear()

    def _await(self, wanted: set[int], deadline: float) -> MspFrame | None:
        """The first reply (or error reply) to one of ``wanted``; others are counted and
        dropped. None when the deadline passes."""
        while True:
            while self._queue:
                frame = self._queue.pop(0)
                if frame.direction is not Direction.REQUEST and frame.command in wanted:
                    return frame
                self._counts["unexpected"] += 1
            left = deadline - self._clock()
            if left <= 0:
                # A stray '$' may be holding real frames hostage in the parser buffer.
                while self._parser.pending and not self._queue:
                    self._queue.extend(self._parser.resync())
                if not self._queue:
                    return None
                continue
            self._read_into_queue(left)

    def _exchange(
        self, data: bytes, frames: int, wanted: Iterable[int], final: int
    ) -> dict[int, MspFrame]:
        """Send ``data`` (``frames`` requests) and collect one reply per ``wanted`` command,
        finishing when the reply to ``final`` arrives (replies come in request order).
        Retries the whole exchange on timeout."""
        want = set(wanted)
        with self._lock:
            self._ensure_link()
            self._counts["requests"] += 1
            rejected_before = {r: self._parser.counters[r] for r in REJECT_REASONS}
            for _attempt in range(self.retries + 1):
                self._drain()
                self._write(data, frames)
                got: dict[int, MspFrame] = {}
                deadline = self._clock() + self.timeout_s
                while final not in got:
                    frame = self._await(want - set(got), deadline)
                    if frame is None:
                        break
                    got[frame.command] = frame
                if final in got:
                    self._silent_requests = 0
                    return got
                self._counts["timeouts"] += 1
            self._counts["failed_requests"] += 1
            self._silent_requests += 1
            names = ", ".join(command_name(c) for c in sorted(want))
            reason = f"no reply from {self.name} to {names} after {self.retries + 1} tries of {self.timeout_s:g} s"
            dropped = _dropped_text(
                self._parser.counters, rejected_before, self._parser.max_payload
            )
            if dropped:
                reason += f" ({dropped})"
            if self.down_after and self._silent_requests >= self.down_after:
                self._mark_down(f"silent for {self._silent_requests} requests")
            raise MspTimeout(reason, dropped)

    @staticmethod
    def _check(frame: MspFrame, counts: dict[str, int]) -> bytes:
        if frame.direction is Direction.ERROR:
            counts["error_replies"] += 1
            raise MspErrorReply(frame.command, command_name(frame.command))
        return frame.payload

    # ------------------------------------------------------------------ requests

    def request(self, command: int, payload: bytes = b"") -> bytes:
        """Send one request and return the reply payload (raises the MspError family)."""
        if isinstance(command, bool) or not isinstance(command, int):
            raise MspValueError(f"MSP command must be an integer, got {command!r}")
        command = int(command)
        data = request_bytes(command, bytes(payload), self.version)  # MspValueError if too big
        got = self._exchange(data, 1, (command,), command)
        return self._check(got[command], self._counts)

    def _typed(self, command: int, decode: Callable[[bytes], T]) -> T:
        payload = self.request(command)
        try:
            return decode(payload)
        except MspDecodeError:
            self._counts["decode_errors"] += 1
            raise
        except (ValueError, IndexError) as exc:  # a struct error is a ValueError subclass
            self._counts["decode_errors"] += 1
            raise MspDecodeError(f"{command_name(command)}: {exc}") from None

    def api_version(self) -> ApiVersion:
        api = self._typed(Cmd.API_VERSION, ApiVersion.decode)
        self._api = api
        return api

    def fc_variant(self) -> FcVariant:
        variant = self._typed(Cmd.FC_VARIANT, FcVariant.decode)
        self._variant = variant
        return variant

    def known_api(self) -> tuple[int, int] | None:
        """The FC's MSP API version (asked once per link-up), or None if it would not say."""
        if self._api is None:
            try:
                self.api_version()
            except (MspErrorReply, MspDecodeError, MspTimeout):
                return None
        return (self._api.major, self._api.minor) if self._api is not None else None

    def raw_imu_units(self) -> RawImuUnits:
        """How this FC's MSP_RAW_IMU is scaled (variant and API version, asked once)."""
        if self._variant is None:
            with contextlib.suppress(MspErrorReply, MspDecodeError, MspTimeout):
                self.fc_variant()
        variant = self._variant.identifier if self._variant is not None else None
        return raw_imu_units(variant, self.known_api())

    def fc_version(self) -> FcVersion:
        return self._typed(Cmd.FC_VERSION, FcVersion.decode)

    def status(self) -> Status:
        """MSP_STATUS with ``api`` filled in, so its flag names follow the firmware."""
        status = self._typed(Cmd.STATUS, Status.decode)
        return dataclasses.replace(status, api=self.known_api())

    def raw_imu(self) -> RawImu:
        return self._typed(Cmd.RAW_IMU, RawImu.decode)

    def motor(self) -> Motor:
        return self._typed(Cmd.MOTOR, Motor.decode)

    def rc(self) -> Rc:
        return self._typed(Cmd.RC, Rc.decode)

    def raw_gps(self) -> RawGps:
        return self._typed(Cmd.RAW_GPS, RawGps.decode)

    def attitude(self) -> MspAttitude:
        """MSP_ATTITUDE as sent (pitch nose down +); see :meth:`attitude_loadcam`."""
        return self._typed(Cmd.ATTITUDE, MspAttitude.decode)

    def attitude_loadcam(self) -> Attitude:
        """The attitude in loadcam's convention (rad, pitch nose up +)."""
        return attitude_from_msp(self.attitude())

    def altitude(self) -> Altitude:
        return self._typed(Cmd.ALTITUDE, Altitude.decode)

    def analog(self) -> Analog:
        return self._typed(Cmd.ANALOG, Analog.decode)

    def _rc_payload(self, rc: RcCommand) -> bytes:
        if not isinstance(rc, RcCommand):
            raise MspError(f"set_raw_rc needs an RcCommand, got {type(rc).__name__}")
        return SetRawRc.from_rc(rc, self.rcmap).encode()

    def set_raw_rc(self, rc: RcCommand) -> None:
        """Send sticks and switches (mapped through ``rcmap``) and wait for the FC's ack."""
        self.request(Cmd.SET_RAW_RC, self._rc_payload(rc))

    def cycle(self, rc: RcCommand) -> MspAttitude:
        """One pipelined control cycle: SET_RAW_RC and the ATTITUDE request go out back to
        back in one write, then both replies are read, so the loop waits for the link once.
        Returns the attitude message; raises :class:`MspErrorReply` if either was refused."""
        data = request_bytes(Cmd.SET_RAW_RC, self._rc_payload(rc), self.version) + request_bytes(
            Cmd.ATTITUDE, b"", self.version
        )
        got = self._exchange(data, 2, (Cmd.SET_RAW_RC, Cmd.ATTITUDE), Cmd.ATTITUDE)
        ack = got.get(Cmd.SET_RAW_RC)
        if ack is not None:
            self._check(ack, self._counts)
        payload = self._check(got[Cmd.ATTITUDE], self._counts)
        try:
            return MspAttitude.decode(payload)
        except MspDecodeError:
            self._counts["decode_errors"] += 1
            raise

    @property
    def has_multiple_msp(self) -> bool | None:
        """Whether the FC answered MSP_MULTIPLE_MSP (None: not tried on this link yet)."""
        return self._multiple

    def read_many(self, commands: Iterable[int]) -> dict[int, bytes]:
        """Several read commands' reply payloads. Where the FC has MSP_MULTIPLE_MSP (230;
        Betaflight since 4.0) they go in one request, which the FC's serial task answers in
        one run instead of one per command; else (iNAV, old firmware: an error reply, tried
        once per link-up) they are pipelined one request each. A command the FC refuses
        raises :class:`MspErrorReply` either way."""
        cmds = [int(c) for c in commands]
        if not cmds:
            return {}
        out: dict[int, bytes] = {}
        if self._multiple is not False and all(0 < c < 255 for c in cmds):
            try:
                payload = self.request(Cmd.MULTIPLE_MSP, multiple_msp_request(cmds))
            except MspErrorReply:
                if self._multiple is None:
                    self._multiple = False  # not this firmware: fall back below
                else:
                    raise  # it has it, so one of the commands was refused
            else:
                self._multiple = True
                try:
                    out = multiple_msp_replies(cmds, payload)
                except MspDecodeError:
                    self._counts["decode_errors"] += 1
                    raise
        rest = [c for c in cmds if c not in out]
        if rest:
            data = b"".join(request_bytes(c, b"", self.version) for c in rest)
            got = self._exchange(data, len(rest), rest, rest[-1])
            for c in rest:
                frame = got.get(c)
                if frame is None:
                    raise MspTimeout(f"no reply from {self.name} to {command_name(c)}")
                out[c] = self._check(frame, self._counts)
        return out

    def snapshot(self) -> dict[str, Any]:
        """State for status messages: link state, last error and counters."""
        return {
            "link_state": self._state,
            "last_error": self._last_error,
            "counters": self.counters,
        }


def _dropped_text(now: dict[str, int], before: dict[str, int], limit: int) -> str:
    """What the parser threw away since ``before``, in words: a reply that was sent but
    could not be accepted (over ``max_payload``, bad checksum) times out like silence, and
    the timeout should say which it was."""
    parts = [
        f"{now[r] - before[r]} {_DROP_WORDS.get(r, r).format(limit=limit)}"
        for r in REJECT_REASONS
        if r != "garbage_bytes" and now[r] > before[r]
    ]
    return "frames dropped: " + ", ".join(parts) if parts else ""


_DROP_WORDS = {
    "oversize": "with a payload over the {limit}-byte limit (fc.max_payload)",
    "bad_checksum": "with a bad checksum",
    "bad_crc": "with a bad CRC",
    "bad_tunnel": "with a bad v2-over-v1 tunnel",
    "bad_header": "with a bad header",
}


def client_from_config(config: Any, url: str | Transport | None = None) -> MspClient:
    """An :class:`MspClient` set up from a :class:`loadcam.config.Config`: the ``fc``
    section (url, timeout_s, retries, msp_version, reconnect backoff, down_after,
    max_payload) and ``control.rcmap``; ``url`` (or a transport) overrides ``fc.url``
    (e.g. ``--fc``)."""
    fc = config.fc
    return MspClient(
        url or fc.url,
        timeout_s=fc.timeout_s,
        retries=fc.retries,
        rcmap=config.control.rcmap,
        version=fc.msp_version,
        reconnect_min_s=fc.reconnect_min_s,
        reconnect_max_s=fc.reconnect_max_s,
        down_after=fc.down_after,
        max_payload=fc.max_payload,
    )
