"""The MSP flight-controller link (Betaflight / iNAV): codec, typed messages, transports
chosen by URL, a client with timeouts, retries and reconnects. (The simulated FC is
:mod:`loadcam.sim.fc`; it registers the ``sim`` URL.)

Public names (import from here):

* ``MspClient(url_or_transport, timeout_s, retries, rcmap=...)`` — typed calls
  (``api_version()``, ``status()``, ``attitude()``, ``attitude_loadcam()``, ``altitude()``,
  ``rc()``, ``raw_gps()``, ``analog()``, ``motor()``, ``set_raw_rc(rc)``), the pipelined
  ``cycle(rc) -> MspAttitude``, ``counters``, ``link_state``.
* ``RcCommand`` (internal order roll, pitch, yaw, throttle, aux…, µs) and
  ``attitude_from_msp`` / ``msp_from_attitude`` (the one sign conversion at the MSP edge).
* ``parse_url`` / ``open_transport`` — ``serial:///dev/ttyUSB0?baud=115200``,
  ``tcp://HOST:PORT`` and the schemes added by ``register_scheme``.
* The error family: ``MspError`` and its subclasses.
"""

from loadcam.msp.client import MspClient, client_from_config
from loadcam.msp.codec import (
    Direction,
    MspFrame,
    MspParser,
    crc8_dvb_s2,
    encode_frame,
    xor_checksum,
)
from loadcam.msp.errors import (
    MspDecodeError,
    MspError,
    MspErrorReply,
    MspLinkDown,
    MspTimeout,
    MspUrlError,
    MspValueError,
)
from loadcam.msp.messages import (
    ARMING_DISABLE_FLAG_NAMES,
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
    arming_disable_names,
    attitude_from_msp,
    msp_from_attitude,
    parse_rcmap,
)
from loadcam.msp.transport import (
    LinkUrl,
    Scheme,
    SerialTransport,
    TcpTransport,
    Transport,
    open_pty_pair,
    open_transport,
    parse_url,
    register_scheme,
    url_forms,
)

__all__ = [
    "ARMING_DISABLE_FLAG_NAMES",
    "Altitude",
    "Analog",
    "ApiVersion",
    "Cmd",
    "Direction",
    "FcVariant",
    "FcVersion",
    "LinkUrl",
    "Motor",
    "MspAttitude",
    "MspClient",
    "MspDecodeError",
    "MspError",
    "MspErrorReply",
    "MspFrame",
    "MspLinkDown",
    "MspParser",
    "MspTimeout",
    "MspUrlError",
    "MspValueError",
    "RawGps",
    "RawImu",
    "Rc",
    "RcCommand",
    "Scheme",
    "SerialTransport",
    "SetRawRc",
    "Status",
    "TcpTransport",
    "Transport",
    "arming_disable_names",
    "attitude_from_msp",
    "client_from_config",
    "crc8_dvb_s2",
    "encode_frame",
    "msp_from_attitude",
    "open_pty_pair",
    "open_transport",
    "parse_rcmap",
    "parse_url",
    "register_scheme",
    "url_forms",
    "xor_checksum",
]
