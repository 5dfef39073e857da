"""``loadcam fc-info``: ask a flight controller who it is and what it sees, over MSP.

    loadcam fc-info --fc serial:///dev/ttyACM0?baud=115200
    loadcam fc-info --fc tcp://127.0.0.1:5761 --json
    loadcam fc-info --fc sim --watch --count 20

Attitude is printed in loadcam's convention (pitch positive nose up, docs/design.md §2), RC in
the FC's internal order (roll, pitch, yaw, throttle, aux…).

Exit codes: 0 every reply was read; 1 the report is printed but some replies could not be
read (refused with an MSP error, too short, dropped by the parser as oversized or
corrupt, or missing): each one is a ``not read`` line (``problems`` and ``odd_replies``
with ``--json``); 2 no report at all, with a one-line reason — the port cannot be opened,
stays silent for ``--timeout``, or will not say its MSP API version. With ``--watch`` the
exit code is 1 when any attitude line was an error, and stderr counts them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from typing import Any, TypeVar

from loadcam.config import load_config
from loadcam.errors import CliError
from loadcam.msp.client import MspClient, client_from_config
from loadcam.msp.errors import MspDecodeError, MspError, MspErrorReply, MspLinkDown, MspTimeout
from loadcam.msp.messages import Status, attitude_from_msp, firmware_name
from loadcam.msp.replies import ReplyReader
from loadcam.msp.transport import parse_url, url_forms

T = TypeVar("T")
RETRIES = 2


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fc",
        metavar="URL",
        help=f"flight-controller link: {url_forms()} (default: the config's fc.url)",
    )
    parser.add_argument(
        "--config", metavar="FILE", help="vehicle config (fc.url, control.rcmap); default built-ins"
    )
    parser.add_argument(
        "--json", action="store_true", help="print one JSON object (with --watch: one per line)"
    )
    parser.add_argument("--watch", action="store_true", help="stream attitude lines until Ctrl-C")
    parser.add_argument("--count", type=int, metavar="N", help="with --watch: stop after N lines")
    parser.add_argument(
        "--rate",
        type=float,
        default=10.0,
        metavar="HZ",
        help="with --watch: lines per second (default 10)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=1.0,
        metavar="S",
        help="give up on a silent FC after S seconds (spread over 3 tries; default 1.0)",
    )


def _deg(rad: float) -> float:
    return round(math.degrees(rad), 1)


def _status_text(status: Status | None) -> str:
    if status is None:
        return "not reported"
    armed = "ARMED" if status.armed else "disarmed"
    names = status.arming_disable_names
    if names is None:
        return f"{armed}; arming-disable flags not reported by this firmware"
    if not names:
        return f"{armed}; ready to arm" if not status.armed else armed
    return f"{armed}; arming disabled by: {', '.join(names)}"


def _open(args: argparse.Namespace) -> MspClient:

    config = load_config(args.config)
    url = args.fc or config.fc.url
    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        raise CliError(f"--timeout must be a positive number of seconds, got {args.timeout}")
    if args.count is not None and args.count < 1:
        raise CliError(f"--count must be >= 1, got {args.count}")
    if not (args.rate > 0 and math.isfinite(args.rate)):
        raise CliError(f"--rate must be > 0 Hz, got {args.rate}")
    try:
        parse_url(url)
    except MspError as exc:
        raise CliError(str(exc)) from None
    # The whole --timeout is spread over the tries of the first request; a silent FC then
    # ends the command within --timeout. Other fc.* keys (msp_version, ...) come from config.
    fc = dataclasses.replace(
        config.fc, timeout_s=args.timeout / (RETRIES + 1), retries=RETRIES, down_after=0
    )
    client = client_from_config(dataclasses.replace(config, fc=fc), url)
    if client.link_state != "up":
        reason = client.last_error
        client.close()
        raise CliError(reason if reason.startswith("cannot") else f"cannot open {url}: {reason}")
    return client


def _info(client: MspClient) -> dict[str, Any]:
    """Everything fc-info shows. Only MSP_API_VERSION must be answered; any other reply the
    firmware refuses, sends too short, or that the parser drops is reported as not
    available, with the reason in ``problems``."""
    read = ReplyReader()
    api = client.api_version()
    variant = read.get("MSP_FC_VARIANT", client.fc_variant)
    version = read.get("MSP_FC_VERSION", client.fc_version)
    status = read.get("MSP_STATUS", client.status)
    att_msg = read.get("MSP_ATTITUDE", client.attitude)
    att = attitude_from_msp(att_msg) if att_msg is not None else None
    alt = read.get("MSP_ALTITUDE", client.altitude)
    rc = read.get("MSP_RC", client.rc)
    ident = variant.identifier if variant else None
    return {
        "url": client.name,
        "variant": ident,
        "firmware": f"{firmware_name(ident)} {version}" if version else None,
        "fc_version": str(version) if version else None,
        "fc_version_bytes": [version.major, version.minor, version.patch] if version else None,
        "api_version": str(api),
        "armed": status.armed if status else None,
        "arming_disable_flags": status.arming_disable_names if status else None,
        "attitude_deg": [_deg(att.roll), _deg(att.pitch), _deg(att.yaw)] if att else None,
        "altitude_m": alt.altitude_m if alt else None,
        "vario_m_s": alt.vario_m_s if alt else None,
        "rc_us": list(rc.channels_us) if rc else None,
        "status_text": _status_text(status),
        "problems": read.problems,
        "odd_replies": dict(read.kinds),
        "link_state": client.link_state,
        "counters": client.counters,
    }


def _rc_text(rc: list[int] | None) -> str:
    """MSP_RC in words; Betaflight answers an empty list when MSP is not its receiver."""
    if rc is None:
        return "not reported"
    if not rc:
        return "no channels (the FC's receiver is not MSP: set `feature RX_MSP`)"
    names = ("roll", "pitch", "yaw", "throttle")
    text = "  ".join(f"{n} {v}" for n, v in zip(names, rc, strict=False))
    if len(rc) > 4:
        text += f"  aux {' '.join(str(v) for v in rc[4:])}"
    return text


def _firmware_text(info: dict[str, Any]) -> str:
    """``Betaflight 2026.12.0-alpha (BTFL, MSP API 1.49)``: the release name a user knows,
    the variant's identifier and the MSP API version."""
    name = firmware_name(info["variant"])
    version = info["fc_version"] or "?"
    return f"{name} {version} ({info['variant'] or '?'}, MSP API {info['api_version']})"


def _print_info(info: dict[str, Any]) -> None:
    alt = (
        "not reported"
        if info["altitude_m"] is None
        else f"{info['altitude_m']:.2f} m (vario {info['vario_m_s']:+.2f} m/s)"
    )
    if info["attitude_deg"] is None:
        att = "not reported"
    else:
        r, p, y = info["attitude_deg"]
        att = f"roll {r:+.1f}°  pitch {p:+.1f}° (nose up +)  yaw {y:+.1f}°"
    lines = [
        f"flight controller  {info['url']}",
        f"firmware           {_firmware_text(info)}",
        f"status             {info['status_text']}",
        f"attitude           {att}",
        f"altitude           {alt}",
        f"rc (µs)            {_rc_text(info['rc_us'])}",
    ]
    lines += [f"not read           {p}" for p in info["problems"]]
    print("\n".join(lines), flush=True)


def _watch(client: MspClient, args: argparse.Namespace) -> int:
    period = 1.0 / args.rate
    n = failed = 0
    next_t = time.monotonic()
    try:
        while args.count is None or n < args.count:
            failed += _watch_line(client, args)
            n += 1
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
    except KeyboardInterrupt:
        pass
    if failed:
        print(f"fc-info: {failed} of {n} attitude reads failed", file=sys.stderr, flush=True)
    return 1 if failed else 0


def _watch_line(client: MspClient, args: argparse.Namespace) -> int:
    """Print one attitude line; 1 when it was an error."""
    try:
        att = client.attitude_loadcam()
        line: dict[str, Any] = {"attitude_deg": [_deg(att.roll), _deg(att.pitch), _deg(att.yaw)]}
    except (MspTimeout, MspLinkDown, MspErrorReply, MspDecodeError) as exc:
        line = {"error": str(exc)}
    line["link_state"] = client.link_state
    if args.json:
        print(json.dumps(line), flush=True)
    elif "error" in line:
        print(f"no attitude: {line['error']}", flush=True)
    else:
        r, p, y = line["attitude_deg"]
        print(f"roll {r:+6.1f}°  pitch {p:+6.1f}°  yaw {y:+6.1f}°", flush=True)
    return 1 if "error" in line else 0


def run(args: argparse.Namespace) -> int:

    client = _open(args)
    try:
        if args.watch:
            return _watch(client, args)
        if args.timeout > 1.0:  # progress on work that may take more than a second
            print(
                f"asking {client.name} (up to {args.timeout:g} s)...", file=sys.stderr, flush=True
            )
        try:
            info = _info(client)
        except MspTimeout as exc:
            why = (
                exc.dropped
                if exc.dropped
                else "FC powered? right port and baud? MSP enabled on that UART?"
            )
            raise CliError(
                f"no reply from {client.name} to MSP_API_VERSION within {args.timeout:g} s ({why})"
            ) from None
        except MspError as exc:
            raise CliError(str(exc)) from None
        if args.json:
            del info["status_text"]
            print(json.dumps(info), flush=True)
        else:
            _print_info(info)
        return 1 if info["problems"] else 0
    finally:
        client.close()
        sys.stdout.flush()
