"""Byte transports for the MSP link, chosen by one URL (docs/design.md §6).

* ``serial:///dev/ttyUSB0?baud=115200`` — a UART or USB VCP through pyserial (a pty slave
  path works the same way); opened exclusively, since a serial port has one owner.
* ``tcp://HOST:PORT`` — MSP over TCP, e.g. Betaflight SITL on port 5761.
* further schemes registered with :func:`register_scheme` (``sim``, the in-process
  simulated flight controller, is registered by :mod:`loadcam.sim.fc`; the ``loadcam``
  entry point imports it), so this module knows no simulator.

A transport moves bytes only: ``open()``, ``write(data)``, ``read(timeout_s) -> bytes``
(``b""`` when nothing arrived in time), ``close()``. Any sign that the link is gone (EOF,
reset, I/O error, device unplugged) is raised as :class:`MspLinkDown` with the reason;
retrying, timeouts and reconnecting belong to :class:`loadcam.msp.client.MspClient`.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import termios
import time
import tty
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import serial

from loadcam.msp.errors import MspLinkDown, MspUrlError

DEFAULT_BAUD = 115200
_BAUDS = (
    9600,
    19200,
    38400,
    57600,
    115200,
    230400,
    250000,
    400000,
    460800,
    500000,
    921600,
    1000000,
    1500000,
    2000000,
)


class Transport(Protocol):
    """What :class:`~loadcam.msp.client.MspClient` needs from a byte link."""

    name: str

    def open(self) -> None: ...

    def close(self) -> None: ...

    def write(self, data: bytes) -> None: ...

    def read(self, timeout_s: float) -> bytes: ...


@dataclass(frozen=True)
class LinkUrl:
    """A parsed flight-controller URL."""

    kind: str  # the scheme: "serial", "tcp" or a registered one
    path: str = ""
    host: str = ""
    port: int = 0
    baud: int = DEFAULT_BAUD

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"serial://{self.path}?baud={self.baud}"
        if self.kind == "tcp":
            host = f"[{self.host}]" if ":" in self.host else self.host
            return f"tcp://{host}:{self.port}"
        return self.path or self.kind


@dataclass(frozen=True)
class Scheme:
    """One URL scheme: its form for error messages, a parser (``str -> LinkUrl``, raising
    :class:`MspUrlError`) and an opener (``(LinkUrl, connect_timeout_s) -> Transport``)."""

    name: str
    form: str
    parse: Callable[[str], LinkUrl]
    open: Callable[[LinkUrl, float], Transport]


_SCHEMES: dict[str, Scheme] = {}


def register_scheme(scheme: Scheme) -> None:
    """Make ``scheme.name`` URLs parse and open (``name://…``, or the bare ``name``).
    Registering the same name again replaces it."""
    _SCHEMES[scheme.name] = scheme


def url_forms() -> str:
    """The URL forms known now, for help texts and error messages."""
    return ", ".join(s.form for s in _SCHEMES.values())


def parse_url(url: str) -> LinkUrl:
    """Parse a flight-controller URL; a bad one raises :class:`MspUrlError` listing the forms."""
    if not isinstance(url, str) or not url.strip():
        raise MspUrlError(f"flight-controller URL is empty; use one of: {url_forms()}")
    url = url.strip()
    name = url.split("://", 1)[0] if "://" in url else url
    scheme = _SCHEMES.get(name.lower())
    if scheme is None:
        raise MspUrlError(f"unknown flight-controller URL {url!r}; use one of: {url_forms()}")
    return scheme.parse(url)


def _parse_serial(url: str) -> LinkUrl:
    parts = urllib.parse.urlsplit(url)
    path = parts.netloc + parts.path if parts.netloc else parts.path
    if not path.startswith("/"):
        raise MspUrlError(
            f"serial URL needs an absolute device path, got {url!r}; use one of: {url_forms()}"
        )
    query = urllib.parse.parse_qs(parts.query, keep_blank_values=True)
    unknown = set(query) - {"baud"}
    if unknown:
        raise MspUrlError(
            f"serial URL {url!r}: unknown option {sorted(unknown)[0]!r} (only baud=N)"
        )
    baud = DEFAULT_BAUD
    if "baud" in query:
        raw = query["baud"][-1]
        if not raw.isdigit() or int(raw) not in _BAUDS:
            raise MspUrlError(
                f"serial URL {url!r}: baud must be one of {', '.join(map(str, _BAUDS))}, got {raw!r}"
            )
        baud = int(raw)
    return LinkUrl("serial", path=path, baud=baud)


def _parse_tcp(url: str) -> LinkUrl:
    parts = urllib.parse.urlsplit(url)
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = None, None
    if not host or port is None or not 1 <= port <= 65535 or parts.path not in ("", "/"):
        raise MspUrlError(f"tcp URL must be tcp://HOST:PORT with a port in 1..65535, got {url!r}")
    return LinkUrl("tcp", host=host, port=port)


# --------------------------------------------------------------------------- serial


class SerialTransport:
    """A serial device (or pty slave) through pyserial, 8N1, raw, opened exclusively."""

    def __init__(self, path: str, baud: int = DEFAULT_BAUD, write_timeout_s: float = 0.5) -> None:
        self.path = path
        self.baud = baud
        self.name = f"serial://{path}?baud={baud}"
        self._write_timeout_s = write_timeout_s
        self._ser: serial.Serial | None = None

    def open(self) -> None:
        self.close()
        try:
            ser = serial.Serial(
                self.path,
                self.baud,
                timeout=0,
                write_timeout=self._write_timeout_s,
                exclusive=True,
            )
        except (serial.SerialException, OSError, ValueError) as exc:
            raise MspLinkDown(f"cannot open {self.path}: {_reason(exc)}") from exc
        # A fresh pty may not support flushing yet; stale bytes are drained anyway.
        with contextlib.suppress(serial.SerialException, OSError, termios.error):
            ser.reset_input_buffer()
        self._ser = ser

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(OSError, termios.error):  # closing a dead port
                ser.close()

    def _port(self) -> serial.Serial:
        if self._ser is None:
            raise MspLinkDown(f"{self.path} is not open")
        return self._ser

    def write(self, data: bytes) -> None:
        ser = self._port()
        try:
            ser.write(data)
        except (serial.SerialException, OSError, termios.error) as exc:
            self.close()
            raise MspLinkDown(f"write to {self.path} failed: {_reason(exc)}") from exc

    def read(self, timeout_s: float) -> bytes:
        ser = self._port()
        try:
            fd = ser.fileno()
            ready, _, _ = select.select([fd], [], [], max(0.0, timeout_s))
            if not ready:
                return b""
            data: bytes = ser.read(max(1, ser.in_waiting))
        except (serial.SerialException, OSError, termios.error, ValueError) as exc:
            self.close()
            raise MspLinkDown(f"read from {self.path} failed: {_reason(exc)}") from exc
        if not data:
            self.close()
            raise MspLinkDown(f"{self.path} reports data but returned none (device gone?)")
        return data


# --------------------------------------------------------------------------- tcp


class TcpTransport:
    """MSP over TCP (Betaflight/iNAV SITL serve MSP on TCP 5761), Nagle off."""

    def __init__(self, host: str, port: int, connect_timeout_s: float = 1.0) -> None:
        self.host = host
        self.port = port
        self.name = str(LinkUrl("tcp", host=host, port=port))
        self._connect_timeout_s = connect_timeout_s
        self._sock: socket.socket | None = None

    def open(self) -> None:
        self.close()
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self._connect_timeout_s)
        except OSError as exc:
            raise MspLinkDown(f"cannot connect to {self.host}:{self.port}: {_reason(exc)}") from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(None)
        sock.setblocking(False)
        self._sock = sock

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.close()

    def _socket(self) -> socket.socket:
        if self._sock is None:
            raise MspLinkDown(f"{self.name} is not connected")
        return self._sock

    def write(self, data: bytes) -> None:
        sock = self._socket()
        view = memoryview(data)
        deadline = time.monotonic() + 1.0
        try:
            while view:
                try:
                    sent = sock.send(view)
                    view = view[sent:]
                except BlockingIOError:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        raise TimeoutError("send buffer full for 1 s") from None
                    select.select([], [sock], [], left)
        except OSError as exc:
            self.close()
            raise MspLinkDown(f"send to {self.name} failed: {_reason(exc)}") from exc

    def read(self, timeout_s: float) -> bytes:
        sock = self._socket()
        try:
            ready, _, _ = select.select([sock], [], [], max(0.0, timeout_s))
            if not ready:
                return b""
            data = sock.recv(65536)
        except BlockingIOError:
            return b""
        except (OSError, ValueError) as exc:  # ValueError: the socket was closed under us
            self.close()
            raise MspLinkDown(f"receive from {self.name} failed: {_reason(exc)}") from exc
        if not data:
            self.close()
            raise MspLinkDown(f"{self.name} closed the connection")
        return data


def open_transport(url: str | LinkUrl, connect_timeout_s: float = 1.0) -> Transport:
    """The (not yet opened) transport for ``url``. ``connect_timeout_s`` bounds a TCP
    connect (a control loop that reconnects must not stall on an unreachable host)."""
    link = parse_url(url) if isinstance(url, str) else url
    scheme = _SCHEMES.get(link.kind)
    if scheme is None:
        raise MspUrlError(f"no transport for {link.kind!r} URLs; use one of: {url_forms()}")
    return scheme.open(link, connect_timeout_s)


register_scheme(
    Scheme(
        "serial",
        "serial:///dev/ttyUSB0?baud=115200",
        _parse_serial,
        lambda link, _timeout_s: SerialTransport(link.path, link.baud),
    )
)
register_scheme(
    Scheme(
        "tcp",
        "tcp://HOST:PORT",
        _parse_tcp,
        lambda link, timeout_s: TcpTransport(link.host, link.port, timeout_s),
    )
)


# --------------------------------------------------------------------------- pty


def open_pty_pair() -> tuple[int, int, str]:
    """A pseudo-terminal pair in raw mode: ``(master_fd, slave_fd, slave_path)``. What is
    written to the master is read from the slave path (e.g. by ``serial://PATH``) and back."""
    master, slave = os.openpty()
    tty.setraw(slave, termios.TCSANOW)
    attrs = termios.tcgetattr(slave)
    attrs[3] &= ~termios.ECHO
    termios.tcsetattr(slave, termios.TCSANOW, attrs)
    return master, slave, os.ttyname(slave)


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
