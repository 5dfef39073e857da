"""``loadcam fc-info`` and ``loadcam doctor`` against an FC whose replies to one command are
refused, emptied, cut short, padded, randomised, blown up past the client's payload limit
or sent under another command number: never a traceback; every odd answer is a one-line
problem naming the command, counted, and the exit code says so.

The peer is the simulated FC on real TCP loopback or a real pty, with one command's reply
rewritten the way firmware of another release or variant (or a bad link) answers:
Betaflight with the default RX_UDP receiver answers MSP_RC with no channels, iNAV sends an
11-byte MSP_STATUS, a 1.49 firmware appends its release name to MSP_FC_VERSION.

Which answers count as odd is written here from the layouts (the least a decoder needs),
not from loadcam's decoders: a payload shorter than that, an error reply, a frame the
parser must drop (oversized) and a reply to another command. Longer or random payloads
of a readable size are answers loadcam must read without complaint.
"""

from __future__ import annotations

import json
import random
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml
from conftest import free_port

from loadcam import doctor
from loadcam.cli import main
from loadcam.config import load_config
from loadcam.msp import Direction, MspFrame
from loadcam.msp.codec import DEFAULT_MAX_PAYLOAD
from loadcam.msp.messages import Cmd, command_name
from loadcam.sim.fc import SimFlightController


@dataclass(frozen=True)
class Mutation:
    name: str
    kind: str  # "payload" (rewrite it), "error" (answer '!'), "wrong" (another command's reply)
    fn: Callable[[bytes], bytes] = lambda p: p
    oversized: bool = False


class MangledFc(SimFlightController):
    """Answers like the simulated FC, except replies to ``target`` follow ``mutation``."""

    target: int = -1
    mutation: Mutation = Mutation("as is", "payload")

    def handle_frame(self, frame: MspFrame) -> MspFrame | None:
        reply = super().handle_frame(frame)
        if reply is None or frame.command != self.target:
            return reply
        m = self.mutation
        if m.kind == "error":
            return MspFrame(reply.version, Direction.ERROR, reply.command, b"", reply.flags)
        command = reply.command
        if m.kind == "wrong":  # e.g. a reply left over from another request
            command = Cmd.ANALOG if command != Cmd.ANALOG else Cmd.MOTOR
        return MspFrame(reply.version, Direction.REPLY, command, m.fn(reply.payload), reply.flags)


# The least each layout needs (Betaflight msp.c / iNAV fc_msp.c); RC and MODE_RANGES may be
# empty (no channels under a non-MSP receiver; no ranges configured), SET_RAW_RC's ack is.
MIN_SIZE = {
    Cmd.API_VERSION: 3,
    Cmd.FC_VARIANT: 4,
    Cmd.FC_VERSION: 3,
    Cmd.STATUS: 11,
    Cmd.ATTITUDE: 6,
    Cmd.ALTITUDE: 6,
    Cmd.RC: 0,
    Cmd.FEATURE_CONFIG: 4,
    Cmd.MODE_RANGES: 0,
    Cmd.PID_ADVANCED: 18,  # angle_limit is byte 17
    Cmd.RC_TUNING: 14,
    Cmd.SET_RAW_RC: 0,
}
CLI_ANSWER = re.compile(rb"\s*serial_update_rate_hz\s*=\s*\d+\s*")  # name = integer
CLI_MIN = len("serial_update_rate_hz = 1")

FC_INFO_COMMANDS = [
    Cmd.API_VERSION,
    Cmd.FC_VARIANT,
    Cmd.FC_VERSION,
    Cmd.STATUS,
    Cmd.ATTITUDE,
    Cmd.ALTITUDE,
    Cmd.RC,
]
DOCTOR_COMMANDS = [
    Cmd.API_VERSION,
    Cmd.FC_VARIANT,
    Cmd.FC_VERSION,
    Cmd.ATTITUDE,
    Cmd.STATUS,
    Cmd.FEATURE_CONFIG,
    Cmd.MODE_RANGES,
    Cmd.PID_ADVANCED,
    Cmd.RC_TUNING,
    Cmd.CLI_SETTING,
    Cmd.SET_RAW_RC,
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
    Cmd.FEATURE_CONFIG: 4,
    Cmd.MODE_RANGES: 80,
    Cmd.PID_ADVANCED: 43,
    Cmd.RC_TUNING: 24,
    Cmd.CLI_SETTING: len("serial_update_rate_hz = 1000"),
    Cmd.SET_RAW_RC: 0,
}


def _cut_sizes(cmd: int, size: int) -> list[int]:
    """Every size below a short layout's; for longer ones the small sizes, both sides of
    the least the layout needs, and a few inside (MSP_STATUS's optional tail starts at 16)."""
    if size <= 12:
        return list(range(1, size))
    lo = MIN_SIZE.get(cmd, CLI_MIN)
    return sorted(
        {1, 2, 3, 5, 8, lo - 1, lo, lo + 1, 16, size // 2, size - 1} - {0} & set(range(size))
    )


def mutations(cmd: int, rng: random.Random, *, few: bool = False) -> list[Mutation]:
    size = REPLY_SIZES[cmd]
    out = [
        Mutation("error reply", "error"),
        Mutation("reply to another command", "wrong"),
        # Past the client's limit: the parser drops the frame, the request times out.
        Mutation("oversized", "payload", lambda p: p + bytes(DEFAULT_MAX_PAYLOAD + 1), True),
    ]
    if size:
        out.append(Mutation("empty", "payload", lambda p: b""))
    if few:
        return [*out, Mutation(f"cut to {size // 2}", "payload", lambda p: p[: size // 2])]
    out += [Mutation(f"cut to {n}", "payload", lambda p, n=n: p[:n]) for n in _cut_sizes(cmd, size)]
    for n in (1, 7, 250):
        extra = bytes(rng.randrange(256) for _ in range(n))
        out.append(Mutation(f"+{n} random bytes", "payload", lambda p, e=extra: p + e))
    for i in range(2 if size else 0):  # same size, random content
        junk = bytes(rng.randrange(256) for _ in range(size))
        out.append(Mutation(f"random {size} bytes #{i}", "payload", lambda p, j=junk: j))
    return out


def is_odd(cmd: int, m: Mutation) -> bool:
    """Whether loadcam must report this answer as not read."""
    if cmd == Cmd.CLI_SETTING and m.kind == "error":
        return False  # MSP2_CLI_SETTING came with API 1.48; the simulated FC is 1.46
    if m.kind != "payload" or m.oversized:
        return True
    sent = m.fn(bytes(REPLY_SIZES[cmd]) if cmd != Cmd.CLI_SETTING else CLI_REPLY)
    if cmd == Cmd.CLI_SETTING:
        return CLI_ANSWER.fullmatch(sent.split(b"\0", 1)[0]) is None
    return len(sent) < MIN_SIZE[cmd]


CLI_REPLY = b"serial_update_rate_hz = 1000"


def cases(commands: list[Cmd], *, few: bool = False) -> Iterator[tuple[Cmd, Mutation]]:
    rng = random.Random(11)
    for cmd in commands:
        for m in mutations(cmd, rng, few=few):
            yield cmd, m


@pytest.fixture(scope="module")
def fc() -> Iterator[MangledFc]:
    sim = MangledFc(rx_loss_s=5.0)
    yield sim
    sim.close()


@pytest.fixture(scope="module")
def tcp_url(fc: MangledFc) -> str:
    return f"tcp://127.0.0.1:{fc.serve_tcp('127.0.0.1', free_port())}"


@pytest.fixture(scope="module")
def pty_url(fc: MangledFc) -> str:
    return f"serial://{fc.serve_pty()}"


# --------------------------------------------------------------------------- fc-info


@pytest.mark.parametrize(
    ("link", "as_json"), [("tcp", False), ("pty", True)], ids=["tcp-text", "pty-json"]
)
def test_fc_info_reports_every_odd_reply(
    fc: MangledFc,
    request: pytest.FixtureRequest,
    link: str,
    as_json: bool,
    capsys: pytest.CaptureFixture[str],
) -> None:
    url = request.getfixturevalue(f"{link}_url")
    checked = 0
    for cmd, m in cases(FC_INFO_COMMANDS):
        fc.target, fc.mutation = cmd, m
        what = f"{command_name(cmd)} {m.name}"
        args = ["fc-info", "--fc", url, "--timeout", "0.3"]
        code = main([*args, "--json"] if as_json else args)  # an exception fails the test
        out, err = capsys.readouterr()
        assert "Traceback" not in out + err, what
        odd = is_odd(cmd, m)
        if cmd == Cmd.API_VERSION:  # required to talk at all: no report, one line
            assert code == (2 if odd else 0), f"{what}: exit {code} {err}"
            if odd:
                assert len(err.strip().splitlines()) == 1, f"{what}: {err!r}"
                assert "MSP_API_VERSION" in err, f"{what}: {err!r}"
            continue
        assert code == (1 if odd else 0), f"{what}: exit {code}\n{out}{err}"
        if as_json:
            info = json.loads(out)
            problems = info["problems"]
            assert sum(info["odd_replies"].values()) == len(problems), what
            counters = info["counters"]
            if m.kind == "error":
                assert counters["error_replies"] >= 1, what
            if m.oversized:
                assert counters["oversize"] >= 1, what
            if m.kind == "wrong":
                assert counters["unexpected"] >= 1, what
        else:
            assert "flight controller" in out and "rc (µs)" in out, what
            problems = [ln[19:] for ln in out.splitlines() if ln.startswith("not read")]
        if odd:
            assert problems and command_name(cmd) in problems[0], f"{what}: {problems}"
            assert all("\n" not in p for p in problems)
            if m.oversized:
                assert "payload over the 4096-byte limit" in problems[0], problems
        else:
            assert problems == [], f"{what}: {problems}"
        checked += 1
    assert checked > 80


def test_fc_info_reads_the_release_name_of_calendar_versions(
    fc: MangledFc, tcp_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # MSP_FC_VERSION as Betaflight 2026.12.0-alpha SITL sent it (recorded, API 1.49).
    recorded = bytes.fromhex("1a0c000f323032362e31322e302d616c706861")
    fc.target, fc.mutation = Cmd.FC_VERSION, Mutation("recorded", "payload", lambda p: recorded)
    assert main(["fc-info", "--fc", tcp_url, "--json", "--timeout", "1"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["fc_version"] == "2026.12.0-alpha"
    assert info["firmware"] == "Betaflight 2026.12.0-alpha"
    assert info["fc_version_bytes"] == [26, 12, 0]
    assert main(["fc-info", "--fc", tcp_url, "--timeout", "1"]) == 0
    assert "Betaflight 2026.12.0-alpha (BTFL, MSP API 1.46)" in capsys.readouterr().out


def test_rc_without_channels_says_why(
    fc: MangledFc, tcp_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # Betaflight under its default receiver (not MSP) answers MSP_RC with no channels: a
    # valid answer, so exit 0, and the report says what to change.
    fc.target, fc.mutation = Cmd.RC, Mutation("empty", "payload", lambda p: b"")
    assert main(["fc-info", "--fc", tcp_url, "--timeout", "1"]) == 0
    out = capsys.readouterr().out
    assert "no channels" in out and "RX_MSP" in out


def test_short_attitude_is_named_in_the_report(
    fc: MangledFc, tcp_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    fc.target, fc.mutation = Cmd.ATTITUDE, Mutation("cut", "payload", lambda p: p[:3])
    assert main(["fc-info", "--fc", tcp_url, "--json", "--timeout", "1"]) == 1
    info = json.loads(capsys.readouterr().out)
    assert info["attitude_deg"] is None
    assert info["problems"] == ["MSP_ATTITUDE needs at least 6 bytes, got 3"]
    assert info["odd_replies"] == {"short": 1}


def test_a_silent_fc_is_not_asked_again_and_again(
    fc: MangledFc, tcp_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # The reply never comes (another command's reply instead): the first miss costs the
    # timeout, the rest are not asked.
    fc.target, fc.mutation = Cmd.STATUS, Mutation("wrong", "wrong")
    assert main(["fc-info", "--fc", tcp_url, "--json", "--timeout", "0.3"]) == 1
    info = json.loads(capsys.readouterr().out)
    assert info["odd_replies"] == {"missing": 1, "not asked": 3}
    assert info["problems"][1] == "MSP_ATTITUDE: not asked (the FC stopped answering at MSP_STATUS)"


def test_watch_counts_failed_lines_in_its_exit_code(
    fc: MangledFc, tcp_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    fc.target, fc.mutation = Cmd.ATTITUDE, Mutation("cut", "payload", lambda p: p[:5])
    args = ["fc-info", "--fc", tcp_url, "--watch", "--count", "3", "--rate", "50"]
    assert main([*args, "--json"]) == 1
    out, err = capsys.readouterr()
    lines = [json.loads(ln) for ln in out.splitlines()]
    assert [ln["error"] for ln in lines] == ["MSP_ATTITUDE needs at least 6 bytes, got 5"] * 3
    assert err.strip() == "fc-info: 3 of 3 attitude reads failed"
    fc.target = -1
    assert main(args) == 0


# --------------------------------------------------------------------------- doctor


def _doctor_checks(url: str) -> list[doctor.Check]:
    return doctor.check_fc(url, load_config(None), timeout_s=0.3)


@pytest.mark.parametrize("link", ["tcp", "pty"])
def test_doctor_reports_every_odd_reply(
    fc: MangledFc, request: pytest.FixtureRequest, link: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(doctor, "PROBE_S", 0.01)  # the receiver probe: one SET_RAW_RC
    url = request.getfixturevalue(f"{link}_url")
    checked = 0
    for cmd, m in cases(DOCTOR_COMMANDS, few=link == "pty"):
        fc.target, fc.mutation = cmd, m
        what = f"{command_name(cmd)} {m.name}"
        checks = _doctor_checks(url)  # an exception fails the test
        for c in checks:
            assert "\n" not in c.line(), f"{what}: {c.line()!r}"
        by_name = {c.name: c for c in checks}
        odd = is_odd(cmd, m)
        if cmd == Cmd.API_VERSION:
            if odd:
                assert [c.level for c in checks] == ["FAIL"], what
                assert "MSP_API_VERSION" in checks[0].message, what
            else:
                assert "fc replies" not in by_name, what
            continue
        if odd:
            summary = by_name.get("fc replies")
            assert summary is not None and summary.level == "FAIL", f"{what}: {checks}"
            assert command_name(cmd) in summary.message, f"{what}: {summary.message}"
            # ... and the check that needed the reply says why it could not pass.
            needed = [c for c in checks if c.name != "fc replies" and c.level == "FAIL"]
            assert any(command_name(cmd) in c.message for c in needed) or cmd in (
                Cmd.FC_VARIANT,
                Cmd.FC_VERSION,
            ), f"{what}: {[c.line() for c in checks]}"
        else:
            assert "fc replies" not in by_name, f"{what}: {by_name['fc replies'].message}"
        checked += 1
    assert checked > (40 if link == "pty" else 150)


def test_doctor_exit_code_and_json_count_the_odd_replies(
    fc: MangledFc,
    tcp_url: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setattr(doctor, "PROBE_S", 0.05)
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text(yaml.safe_dump({"vehicle": {"id": "q"}, "bus": {"listen": []}}))
    base = ["doctor", "--json", "--config", str(cfg), "--fc", tcp_url, "--timeout", "0.3"]
    fc.target = -1
    main(base)  # (the built-in config WARNs and FAILs elsewhere: not this test's concern)
    report = json.loads(capsys.readouterr().out)
    assert "fc replies" not in [c["name"] for c in report["checks"]]
    fc.target, fc.mutation = Cmd.PID_ADVANCED, Mutation("cut to 17", "payload", lambda p: p[:17])
    assert main(base) == 1
    report = json.loads(capsys.readouterr().out)
    assert not report["ok"]
    by_name = {c["name"]: c for c in report["checks"]}
    assert by_name["angle_limit"]["level"] == "FAIL"
    assert "MSP_PID_ADVANCED" in by_name["angle_limit"]["message"]
    assert by_name["fc replies"]["message"].startswith("1 odd reply: 1 short: MSP_PID_ADVANCED")
