"""``loadcam fc-info`` against an FC whose replies are cut short, padded, refused, emptied or
blown up past the client's payload limit: every answer ends in a report or a one-line
error (exit 0 or 2), never a traceback.

The peer is the simulated FC on real TCP loopback with one command's reply rewritten,
the way firmware of another release or variant answers (Betaflight with the default
RX_UDP receiver answers MSP_RC with no channels; iNAV sends an 11-byte MSP_STATUS).
"""

from __future__ import annotations

import json
import random
from collections.abc import Callable, Iterator

import pytest
from conftest import free_port

from loadcam.cli import main
from loadcam.msp import Direction, MspFrame
from loadcam.msp.codec import DEFAULT_MAX_PAYLOAD
from loadcam.msp.messages import Cmd
from loadcam.sim.fc import SimFlightController

Mutation = Callable[[bytes], bytes | None]  # reply payload -> new payload, None = error reply


class MangledFc(SimFlightController):
    """Answers like the simulated FC, except ``mutate`` rewrites the reply to ``target``."""

    target: int = -1
    mutate: Mutation = staticmethod(lambda p: p)

    def handle_frame(self, frame: MspFrame) -> MspFrame | None:
        reply = super().handle_frame(frame)
        if reply is None or frame.command != self.target:
            return reply
        payload = self.mutate(reply.payload)
        if payload is None:
            return MspFrame(reply.version, Direction.ERROR, reply.command, b"", reply.flags)
        return MspFrame(reply.version, Direction.REPLY, reply.command, payload, reply.flags)


@pytest.fixture(scope="module")
def fc() -> Iterator[tuple[MangledFc, int]]:
    sim = MangledFc(rx_loss_s=5.0)
    port = sim.serve_tcp("127.0.0.1", free_port())
    yield sim, port
    sim.close()


FC_INFO_COMMANDS = [
    Cmd.API_VERSION,
    Cmd.FC_VARIANT,
    Cmd.FC_VERSION,
    Cmd.STATUS,
    Cmd.ATTITUDE,
    Cmd.ALTITUDE,
    Cmd.RC,
]
REPLY_SIZES = {  # what loadcam's simulated FC sends (Betaflight's layouts)
    Cmd.API_VERSION: 3,
    Cmd.FC_VARIANT: 4,
    Cmd.FC_VERSION: 3,
    Cmd.STATUS: 24,
    Cmd.ATTITUDE: 6,
    Cmd.ALTITUDE: 6,
    Cmd.RC: 36,
}


def _mutations(size: int, rng: random.Random) -> list[tuple[str, Mutation]]:
    out: list[tuple[str, Mutation]] = [("error reply", lambda p: None), ("empty", lambda p: b"")]
    for n in range(1, size):
        out.append((f"cut to {n}", lambda p, n=n: p[:n]))
    for n in (1, 2, 3, 7, 16, 64, 250):
        extra = bytes(rng.randrange(256) for _ in range(n))
        out.append((f"+{n} random bytes", lambda p, e=extra: p + e))
    for n in range(1, size + 1):  # same size, random content
        junk = bytes(rng.randrange(256) for _ in range(size))
        out.append((f"random {size} bytes #{n}", lambda p, j=junk: j))
    # Past the client's limit: the parser drops the frame and fc-info times out cleanly.
    out.append(("oversized", lambda p: p + bytes(DEFAULT_MAX_PAYLOAD + 1)))
    return out


def _cases() -> Iterator[tuple[int, str, Mutation]]:
    rng = random.Random(11)
    for cmd in FC_INFO_COMMANDS:
        for name, m in _mutations(REPLY_SIZES[cmd], rng):
            yield cmd, name, m


@pytest.mark.parametrize("as_json", [False, True], ids=["text", "json"])
def test_fc_info_survives_every_reply_size(
    fc: tuple[MangledFc, int], as_json: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    sim, port = fc
    seen_codes: dict[int, int] = {}
    for cmd, name, mutation in _cases():
        sim.target, sim.mutate = cmd, mutation
        args = ["fc-info", "--fc", f"tcp://127.0.0.1:{port}", "--timeout", "0.6"]
        code = main([*args, "--json"] if as_json else args)  # an exception fails the test
        out, err = capsys.readouterr()
        assert code in (0, 2), f"{cmd} {name}: exit {code}"
        assert "Traceback" not in out + err, f"{cmd} {name}"
        if code == 2:
            assert len(err.strip().splitlines()) == 1, f"{cmd} {name}: {err!r}"
            # Only the API version is required to talk to an FC at all; any other command
            # refused or mangled still gives a report.
            assert cmd == Cmd.API_VERSION or name == "oversized", f"{cmd} {name}: {err}"
        elif as_json:
            info = json.loads(out)
            assert info["api_version"]
        else:
            assert "flight controller" in out and "rc (µs)" in out
        seen_codes[code] = seen_codes.get(code, 0) + 1
    assert seen_codes.get(0, 0) > 0 and seen_codes.get(2, 0) > 0


def test_rc_without_channels_says_why(
    fc: tuple[MangledFc, int], capsys: pytest.CaptureFixture[str]
) -> None:
    # Betaflight under its default receiver (not MSP) answers MSP_RC with no channels.
    sim, port = fc
    sim.target, sim.mutate = Cmd.RC, (lambda p: b"")
    assert main(["fc-info", "--fc", f"tcp://127.0.0.1:{port}", "--timeout", "1"]) == 0
    out = capsys.readouterr().out
    assert "no channels" in out and "RX_MSP" in out


def test_short_status_is_named_in_the_report(
    fc: tuple[MangledFc, int], capsys: pytest.CaptureFixture[str]
) -> None:
    sim, port = fc
    sim.target, sim.mutate = Cmd.ATTITUDE, (lambda p: p[:3])
    assert main(["fc-info", "--fc", f"tcp://127.0.0.1:{port}", "--json", "--timeout", "1"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["attitude_deg"] is None
    assert info["problems"] == ["MSP_ATTITUDE needs at least 6 bytes, got 3"]
