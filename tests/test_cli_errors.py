"""What a user hits from the command line: bad input, no device, nothing listening, a closed
pipe. Each case runs the real ``loadcam`` in a subprocess and checks the exit code, that the
last stderr line says what is wrong (naming the file or value) and that no traceback leaks.

Add a case to ``CASES`` for every new sub-command or flag: ``Case(id, argv, rc, needle)``;
``{tmp}`` in an argument is the test's folder, ``{port}`` a free loopback port; ``files``
are written first (bytes or text, relative to ``{tmp}``). ``one_line`` asks for exactly one
stderr line (bad input found before any work starts).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from conftest import free_port

ROOT = Path(__file__).resolve().parents[1]

JPEG = b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00\xff\xdb" + bytes(
    range(256)
)
UTF16_YAML = "vehicle:\n  id: quad1\n".encode("utf-16")
SYNTAX_YAML = "vehicle: {id: quad1\ncontrol:\n  rate_hz: [\n"
WRONG_TYPE_YAML = "control:\n  rate_hz: fast\n"
DUPLICATE_YAML = "control:\n  rate_hz: 50\nload:\n  cable_length_m: 1.2\ncontrol:\n  rate_hz: 60\n"
CORRUPT = {f"bad/{i:03d}.png": os.urandom(300) for i in range(3)}


@dataclass(frozen=True)
class Case:
    id: str
    argv: list[str]
    rc: int
    needle: str
    files: dict[str, bytes | str] = field(default_factory=dict)
    one_line: bool = False
    timeout_s: float = 60.0
    stdout: bool = False  # the reason is a report line on stdout (doctor's FAIL lines)
    env: dict[str, str] = field(default_factory=dict)  # set (or, when "", unset) for the run
    no_stdout: bool = False  # nothing may reach stdout (no empty table before giving up)


# Every sub-command that reads --config, with what else it needs to get that far.
CONFIG_COMMANDS: dict[str, list[str]] = {
    "track": ["--source", "sim", "--no-bus"],
    "control": ["--fc", "sim", "--duration", "1"],
    "fc-info": ["--fc", "sim"],
    "monitor": ["--duration", "1"],
    "tune": ["--source", "sim"],
    "calibrate": ["--images", "{tmp}", "--board", "9x6", "--square-m", "0.025"],
    "record": ["--source", "sim", "--out", "{tmp}/rec"],
    "render": ["--out", "{tmp}/ren", "--kind", "swing", "--frames", "1"],
    "sim": ["--fast", "--scenario", "step"],
    "demo": ["--out", "{tmp}/demo"],
    "doctor": [],
    "gateway": [],
    "view": ["--replay", "{tmp}", "--save", "{tmp}/v.rrd"],
}

BAD_CONFIGS: list[tuple[str, dict[str, bytes | str], str, str]] = [
    # id, files, --config value, needle
    ("missing", {}, "{tmp}/nowhere.yaml", "cannot read config"),
    ("folder", {"dir/x": ""}, "{tmp}/dir", "is a folder"),
    ("jpeg", {"cam.jpg": JPEG}, "{tmp}/cam.jpg", "is not UTF-8 text"),
    ("utf16", {"u16.yaml": UTF16_YAML}, "{tmp}/u16.yaml", "UTF-16? save it as UTF-8"),
    ("syntax", {"s.yaml": SYNTAX_YAML}, "{tmp}/s.yaml", "s.yaml:2:8: not valid YAML"),
    ("wrong-type", {"t.yaml": WRONG_TYPE_YAML}, "{tmp}/t.yaml", "control.rate_hz"),
    ("duplicate", {"d.yaml": DUPLICATE_YAML}, "{tmp}/d.yaml", "'control' appears twice"),
]

CASES: list[Case] = [
    *(
        Case(
            f"{cmd}-config-{bad_id}",
            [cmd, *extra, "--config", value],
            2,
            needle,
            files=files,
            one_line=cmd != "doctor",
            stdout=cmd == "doctor",
        )
        for cmd, extra in CONFIG_COMMANDS.items()
        for bad_id, files, value, needle in BAD_CONFIGS
        # every command with every bad file would be ~80 processes: all files on two
        # commands, the non-UTF-8 file (the item that used to crash) on every one
        if cmd in ("track", "doctor") or bad_id == "jpeg"
    ),
    # bench --seed is the accuracy benchmark's alone
    Case(
        "bench-seed-not-accuracy", ["bench", "msp", "--seed", "5"], 2,
        "--seed is the accuracy benchmark's", one_line=True,
    ),
    # monitor --replay: the wrong kind of file, not text at all, missing
    Case(
        "monitor-replay-jpeg", ["monitor", "--replay", "{tmp}/a.jpg"], 2,
        "a.jpg is not a `loadcam monitor --record` recording (line 1: not UTF-8 text)",
        files={"a.jpg": JPEG}, one_line=True,
    ),
    Case(
        "monitor-replay-yaml", ["monitor", "--replay", "{tmp}/c.yaml"], 2,
        "c.yaml is not a `loadcam monitor --record` recording (line 1: not a JSON line",
        files={"c.yaml": "vehicle: {id: q}\n"}, one_line=True,
    ),
    Case(
        "monitor-replay-json-not-record", ["monitor", "--replay", "{tmp}/x.jsonl"], 2,
        "x.jsonl is not a `loadcam monitor --record` recording (line 1: no 'key' field)",
        files={"x.jsonl": '{"seq": 1, "t_rx_ns": 5}\n' * 20}, one_line=True,
    ),
    # nothing listening / no device: one line within the timeout, non-zero exit
    Case(
        "monitor-nothing-listening",
        ["monitor", "--connect", "tcp/127.0.0.1:{port}", "--listen", "none", "--wait", "2"],
        1, "nothing answered at tcp/127.0.0.1:", no_stdout=True,
    ),
    Case(
        "control-fc-refused",
        ["control", "--fc", "tcp://127.0.0.1:{port}", "--duration", "1", "--no-blackbox",
         "--listen", "none"],
        1, "never answered (cannot connect to 127.0.0.1:",
    ),
    Case(
        "control-fc-no-serial-device",
        ["control", "--fc", "serial:///dev/loadcam-no-such-tty", "--duration", "1",
         "--no-blackbox", "--listen", "none"],
        1, "the FC at serial:///dev/loadcam-no-such-tty never answered (cannot open",
    ),
    Case(
        "track-no-camera",
        ["track", "--source", "camera:/dev/video-loadcam-none", "--no-bus", "--wait", "1"],
        1, "no frame within 1 s: cannot open the device: /dev/video-loadcam-none does not exist",
    ),
    # bad inputs found after the start
    Case(
        "track-all-frames-corrupt", ["track", "--source", "frames:{tmp}/bad", "--no-bus"], 2,
        "no readable frame in frames:", files=CORRUPT,
    ),
    Case(
        "record-all-frames-corrupt",
        ["record", "--source", "frames:{tmp}/bad", "--out", "{tmp}/rec"], 2,
        "no readable frame in frames:", files=CORRUPT,
    ),
    Case(
        "record-over-a-recording",
        ["record", "--source", "sim", "--out", "{tmp}/rec", "--max-frames", "1"], 2,
        "already holds a recording (meta.jsonl); pass --force", files={"rec/meta.jsonl": ""},
        one_line=True,
    ),
    Case(
        "sim-vision-without-fast", ["sim", "--vision", "model"], 2,
        "--vision model needs --fast", one_line=True,
    ),
    Case(
        "doctor-zenoh-config-missing", ["doctor", "--config", "{tmp}/g.yaml", "--fc", "sim"], 1,
        "Zenoh config file '/nonexistent/zenoh-ground.json5' does not exist",
        files={"g.yaml": "bus: {zenoh_config: /nonexistent/zenoh-ground.json5}\n"},
        stdout=True,
    ),
    # Zenoh's own errors: one line, no Rust source paths
    Case(
        "monitor-zenoh-config-not-json5", ["monitor", "--config", "{tmp}/g.yaml"], 2,
        "z.json5' is not valid: line 1, column 1: expected",
        files={"z.json5": "{bad json5", "g.yaml": "bus: {zenoh_config: z.json5}\n"},
        one_line=True,
    ),
    Case(
        "monitor-listen-not-here", ["monitor", "--listen", "tcp/192.0.2.1:7", "--duration", "1"],
        2, "Cannot assign requested address", one_line=True,
    ),
    # tune: never send the config's thresholds by accident; S/V bounds the wrong way round
    Case(
        "tune-online-without-thresholds",
        ["tune", "--vehicle", "t1", "--connect", "tcp/127.0.0.1:{port}", "--listen", "none"], 2,
        "online tuning needs the thresholds to send: --hsv-lo/--hsv-hi", one_line=True,
    ),
    Case(
        "tune-online-nothing-there",
        ["tune", "--vehicle", "t1", "--connect", "tcp/127.0.0.1:{port}", "--listen", "none",
         "--hsv-lo", "0,0,0", "--hsv-hi", "179,255,60", "--timeout", "1"], 1,
        "tracker did not answer",
    ),
    Case(
        "tune-value-bounds-inverted",
        ["tune", "--source", "sim", "--hsv-lo", "0,0,200", "--hsv-hi", "179,255,60"],
        2, "detect.hsv_lo value (200) is above hsv_hi's (60)", one_line=True,
    ),
    Case(
        "config-saturation-bounds-inverted",
        ["track", "--source", "sim", "--no-bus", "--config", "{tmp}/s.yaml"], 2,
        "detect.hsv_lo saturation (90) is above hsv_hi's (40)",
        files={"s.yaml": "detect: {hsv_lo: [0, 90, 0], hsv_hi: [179, 40, 255]}\n"}, one_line=True,
    ),
    # view (Rerun): a wrong file, nothing listening, a recording name it would not write
    Case(
        "view-replay-jpeg", ["view", "--replay", "{tmp}/a.jpg", "--save", "{tmp}/v.rrd"], 2,
        "is not a `loadcam monitor --record` recording (line 1: not UTF-8 text); nor a black-box",
        files={"a.jpg": JPEG}, one_line=True,
    ),
    Case(
        "view-replay-empty-folder", ["view", "--replay", "{tmp}/d", "--save", "{tmp}/v.rrd"], 2,
        "no monitor-*.jsonl recording in the folder", files={"d/x.txt": ""}, one_line=True,
    ),
    Case(
        "view-nothing-listening",
        ["view", "--connect", "tcp/127.0.0.1:{port}", "--listen", "none", "--wait", "2",
         "--save", "{tmp}/v.rrd"], 1, "nothing answered at tcp/127.0.0.1:",
    ),
    Case(
        "view-no-display", ["view", "--replay", "{tmp}/d"], 1, "no display for the Rerun viewer",
        files={"d/monitor-1.jsonl": '{"key": "loadcam/d1/preview", "t_rx_ns": 1, "msg": null}\n'},
        env={"DISPLAY": "", "WAYLAND_DISPLAY": ""}, one_line=True,
    ),
    Case("view-save-not-rrd", ["view", "--save", "{tmp}/v.png"], 2,
         "a Rerun recording's name ends in .rrd", one_line=True),
    Case("track-wait-negative", ["track", "--source", "sim", "--wait", "-1"], 2,
         "--wait must be >= 0", one_line=True),
    Case("monitor-wait-negative", ["monitor", "--wait", "-1"], 2, "--wait must be >= 0",
         one_line=True),
]  # fmt: skip


def _fill(arg: str, tmp: Path, port: int) -> str:
    return arg.replace("{tmp}", str(tmp)).replace("{port}", str(port))


def _write(tmp: Path, files: dict[str, bytes | str]) -> None:
    for rel, content in files.items():
        path = tmp / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_gives_one_line_and_no_traceback(case: Case, tmp_path: Path) -> None:
    _write(tmp_path, case.files)
    port = free_port()
    argv = [_fill(a, tmp_path, port) for a in case.argv]
    env = {k: v for k, v in os.environ.items() if case.env.get(k, v) != ""}
    env.update({k: v for k, v in case.env.items() if v})
    out = subprocess.run(
        [sys.executable, "-m", "loadcam", *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=case.timeout_s,
        stdin=subprocess.DEVNULL,
        env=env,
    )
    assert "Traceback" not in out.stderr + out.stdout, out.stderr
    assert ".rs:" not in out.stderr, "a Rust source path reached the user"
    assert out.returncode == case.rc, out.stderr
    if case.no_stdout:
        assert out.stdout == "", out.stdout
    if case.stdout:
        fails = [x for x in out.stdout.splitlines() if x.startswith("FAIL")]
        assert len(fails) == 1 and case.needle in fails[0], out.stdout
        return
    lines = [x for x in out.stderr.splitlines() if x.strip()]
    assert lines, "no reason given"
    assert case.needle in lines[-1], out.stderr
    assert lines[-1].startswith(f"loadcam {argv[0]}: "), lines[-1]
    if case.one_line:
        assert len(lines) == 1, out.stderr


@pytest.mark.parametrize(
    "argv",
    [
        ["monitor", "--duration", "5", "--listen", "none"],
        ["fc-info", "--fc", "sim", "--watch"],
    ],
    ids=["monitor", "fc-info-watch"],
)
def test_a_closed_pipe_stops_quietly(argv: list[str], tmp_path: Path) -> None:
    """``loadcam monitor | head -2``: the reader goes away; exit as SIGPIPE would (141),
    no traceback."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "loadcam", *argv],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        preexec_fn=_default_sigint,
    )
    assert proc.stdout is not None and proc.stderr is not None
    first = proc.stdout.readline()
    assert first.strip(), "nothing printed before the pipe closed"
    proc.stdout.close()
    try:
        err = proc.stderr.read().decode()
        rc = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err, err
    assert rc == 141, err


def test_record_interrupted_before_any_frame_leaves_the_folder_reusable(tmp_path: Path) -> None:
    """Ctrl-C before the first frame: no half-written recording blocks the next run."""
    out = tmp_path / "rec"
    # a camera that is not there never gives a frame: record waits until interrupted
    proc = subprocess.Popen(
        [sys.executable, "-m", "loadcam", "record", "--source", "camera:/dev/video-loadcam-none",
         "--out", str(out)],
        cwd=tmp_path, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint,
    )  # fmt: skip
    assert proc.stderr is not None
    line = proc.stderr.readline()  # the camera source says it cannot open the device
    assert "cannot open the device" in line
    proc.send_signal(signal.SIGINT)
    err = proc.stderr.read()
    assert proc.wait(timeout=30) == 130, err
    assert "Traceback" not in err and "nothing written" in err
    assert not (out / "meta.jsonl").exists() and not (out / "config.yaml").exists()
    again = subprocess.run(
        [sys.executable, "-m", "loadcam", "record", "--source", "sim?fast=1", "--out", str(out),
         "--max-frames", "2"],
        cwd=tmp_path, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert len((out / "meta.jsonl").read_text().splitlines()) == 2
    assert sorted(p.suffix for p in out.iterdir()) == [".jpg", ".jpg", ".jsonl", ".yaml"]


def test_config_numbers_and_duplicates(tmp_path: Path) -> None:
    """YAML 1.2 floats (``2e-2``; PyYAML's YAML 1.1 reads them as strings) are numbers;
    a section written twice is refused instead of the second silently winning."""
    from loadcam.config import ConfigError, load_config

    sci = tmp_path / "sci.yaml"
    sci.write_text("control:\n  d_filter_s: 2e-2\n  kp_xy_per_s2: 1E+0\nload: {mass_kg: .5}\n")
    cfg = load_config(sci)
    assert cfg.control.d_filter_s == 0.02 and cfg.control.kp_xy_per_s2 == 1.0
    assert cfg.load.mass_kg == 0.5
    dup = tmp_path / "dup.yaml"
    dup.write_text(DUPLICATE_YAML)
    with pytest.raises(
        ConfigError, match=r"dup.yaml:5:1: .*'control' appears twice \(first on line 1\)"
    ):
        load_config(dup)
    nested = tmp_path / "nested.yaml"
    nested.write_text("control:\n  rate_hz: 50\n  rate_hz: 60\n")
    with pytest.raises(ConfigError, match=r"nested.yaml:3:3: .*'rate_hz' appears twice"):
        load_config(nested)
    bom = tmp_path / "bom.yaml"
    bom.write_bytes(b"\xef\xbb\xbfvehicle: {id: quad2}\n")
    assert load_config(bom).vehicle.id == "quad2"


@pytest.mark.parametrize(
    "old, new, dest, value",
    [
        (["record", "--source", "sim", "--out", "o", "--frames", "5"], ["--max-frames", "5"], "max_frames", 5),
        (["record", "--source", "sim", "--out", "o", "--jpeg-quality", "70"], ["--quality", "70"], "quality", 70),
        (["doctor", "--camera", "camera:0"], ["--source", "camera:0"], "source", "camera:0"),
        (["bench", "--json", "b.json"], ["--report-json", "b.json"], "report_json", "b.json"),
    ],
)  # fmt: skip
def test_old_spellings_still_parse_but_are_not_advertised(
    old: list[str], new: list[str], dest: str, value: object
) -> None:
    """One flag vocabulary (README's command table); the old spellings stay, hidden from
    --help, for one release."""
    from loadcam.cli import build_parser

    parser = build_parser(old[0])
    assert getattr(parser.parse_args(old), dest) == value
    assert getattr(parser.parse_args([*old[: -len(new)], *new]), dest) == value
    sub = parser._subparsers._group_actions[0].choices[old[0]]  # type: ignore[union-attr]
    assert old[-2] not in sub.format_help() and new[0] in sub.format_help()


def test_tune_save_creates_a_new_file(tmp_path: Path) -> None:
    """``tune --save NEW.yaml``: a new vehicle file holding just the detect section."""
    from loadcam.config import load_config
    from loadcam.tune import save_hsv

    path = tmp_path / "new" / "drone.yaml"
    save_hsv(path, [5, 80, 60], [25, 255, 255])
    assert load_config(path).detect.hsv_lo == [5, 80, 60]
    assert load_config(path).detect.hsv_hi == [25, 255, 255]
    assert path.read_text().splitlines() == [
        "detect:",
        "  hsv_lo: [5, 80, 60]",
        "  hsv_hi: [25, 255, 255]",
    ]
