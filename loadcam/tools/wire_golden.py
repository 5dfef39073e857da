"""``python -m loadcam.tools.wire_golden``: rewrite tests/golden/wire.jsonl, the bytes of one
message per JSON topic (``make golden`` runs it). Add a case here when you add a field."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from loadcam.bus import topics

GOLDEN = Path(__file__).resolve().parents[2] / "tests" / "golden" / "wire.jsonl"

# (topic, fields as loadcam's producers write them)
WIRE_CASES: list[tuple[str, dict[str, Any]]] = [
    ("load", {"seq": 7, "t_capture_ns": 123000000, "valid": True, "pixel": [331.7, 383.95],
              "area_px": 2388.0, "load_ned_m": [0.225177, 0.127717, 0.965911],
              "swing_rad": [0.131461, 0.229033], "latency_ms": 5.0, "reason": "ok",
              "attitude_stale": False, "roi": True, "gimbal_rad": [0.0, 0.0]}),
    ("load", {"seq": 8, "t_capture_ns": 156333333, "valid": False, "pixel": None, "area_px": 0.0,
              "load_ned_m": None, "swing_rad": None, "latency_ms": 4.25, "reason": "bad_shape",
              "attitude_stale": True, "roi": False, "gimbal_rad": [0.18, -0.1]}),
    ("status", {"process": "track", "state": "running", "fps": 29.7, "detection_rate": 0.98,
                "latency_ms": {"p50": 11.0, "p99": 31.5}, "processing_ms": {"p50": 3.0, "p99": 6.5},
                "drops": {"bus_bad_json": 1}, "source": {"name": "sim", "state": "ok", "counters": {}},
                "peers": 1, "attitude": {"received": 10, "age_ms": 4.0, "stale_frames": 0},
                "counters": {"frames": 40, "bus": {"sent": 3}}, "last_error": ""}),
    ("status", {"process": "control", "state": "running", "fps": 100.0,
                "counters": {"loops": 5, "overruns": 0}, "last_error": "", "overruns": 0,
                "link_state": "up", "mode": "position_hold", "armed": True, "fc_armed": True,
                "fc_arming_disabled": [], "last_event": "mode manual -> position_hold (bus)"}),
    ("vehicle/attitude", {"roll_rad": 0.1, "pitch_rad": -0.2, "yaw_rad": 3.0}),
    ("vehicle/pose", {"pos_ned_m": [1.0, 2.0, -1.5], "vel_ned_m_s": [0.1, 0.0, 0.0], "yaw_rad": 0.5,
                      "source": "sim"}),
    ("vehicle/pose", {"pos_ned_m": [1.0, 2.0, -1.5], "yaw_rad": 0.0}),
    ("sim/truth", {"t_sim_s": 1.5, "vehicle_pos_ned_m": [0.0, 0.0, -1.8],
                   "vehicle_vel_ned_m_s": [0.0, 0.0, 0.0], "load_ned_m": [0.0, 0.1, 0.99],
                   "load_pos_ned_m": [0.0, 0.1, -0.81], "swing_rad": [0.1, 0.0], "swing_deg": 5.7,
                   "attitude_rad": [0.0, 0.0, 0.0], "thrust_n": 8.2, "tension_n": 1.0,
                   "slack": False, "rc_us": [1500, 1500, 1500, 1360], "armed": True,
                   "failsafe": False, "held": False, "phase": "hold", "camera_on": True,
                   "ref_ned_m": [0.0, 0.0, -1.8]}),
    ("control/state", {"mode": "swing_free_loiter", "armed": True, "setpoint_ned_m": [0.0, 0.0, -1.8],
                       "rc_us": {"roll": 1500, "pitch": 1480, "yaw": 1500, "throttle": 1360,
                                 "aux": {"5": 1800}},
                       "flags": [], "swing": {"angle_rad": [0.01, 0.02], "rate_rad_s": [0.0, 0.1],
                                              "age_s": 0.03, "bridged": False},
                       "swing_offset_m": [0.01, -0.02], "swing_source": "vision",
                       "events": [], "last_event": "",
                       "pose_ned_m": [0.0, 0.0, -1.8], "fc_armed": True}),
    ("control/state", {"mode": "manual", "armed": False, "setpoint_ned_m": None,
                       "rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1000,
                                 "aux": {}},
                       "flags": ["pose_stale"], "swing": None, "swing_offset_m": [0.0, 0.0],
                       "swing_source": "none",
                       "events": [{"kind": "mode", "old": "position_hold", "new": "manual",
                                   "cause": "bus", "t_ns": 5}],
                       "last_event": "", "pose_ned_m": None, "fc_armed": None}),
    ("control/mode", {"mode": "swing_free_trajectory"}),
    ("control/setpoint", {"pos_ned_m": [1.0, 0.0, -1.8]}),
    ("control/setpoint", {"pos_ned_m": [1.0, 0.0, -1.8], "yaw_rad": 0.5}),
    ("control/trajectory", {"kind": "circle", "center_ned_m": [0.0, 0.0, -1.8], "size_m": 1.0,
                            "period_s": 8.0, "swing_free": True}),
    ("control/arm", {"arm": True}),
    ("control/manual", {"rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1100}}),
    ("control/manual", {"rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1100,
                                  "aux": [1800, 1000]}}),
    ("config/detect", {"hsv_lo": [0, 0, 0], "hsv_hi": [179, 255, 60], "min_area_px": 40}),
    ("load", {"seq": 9, "t_capture_ns": 189666667, "valid": True, "pixel": [331.7, 383.95],
              "area_px": 2388.0, "confidence": 0.8731, "load_ned_m": [0.225177, 0.127717, 0.965911],
              "swing_rad": [0.131461, 0.229033], "latency_ms": 5.0, "reason": "ok",
              "attitude_stale": False, "roi": True, "gimbal_rad": [0.0, 0.0]}),
    # issue 12: the pendulum identified in flight (the cases above write it as null)
    ("control/state", {"mode": "swing_free_loiter", "armed": True, "setpoint_ned_m": [0.0, 0.0, -1.8],
                       "rc_us": {"roll": 1500, "pitch": 1500, "yaw": 1500, "throttle": 1360,
                                 "aux": {"5": 1800}},
                       "flags": ["cable_mismatch"], "swing": None, "swing_offset_m": [0.0, 0.0],
                       "swing_source": "vision", "events": [], "last_event": "",
                       "pose_ned_m": [0.0, 0.0, -1.8], "fc_armed": True,
                       "pendulum": {"length_m": 0.812, "length_sd_m": 0.004, "damping_ratio": 0.01,
                                    "swing_s": 11.5, "ready": True, "config_length_m": 1.0,
                                    "used_length_m": 1.0}}),
]  # fmt: skip


def t_ns_of(i: int) -> int:
    return 1000 + i


def main() -> int:
    with GOLDEN.open("w", encoding="utf-8") as f:
        for i, (topic, fields) in enumerate(WIRE_CASES):
            payload = topics.encode(topic, topics.message(topic, fields), t_ns=t_ns_of(i))
            f.write(json.dumps({"topic": topic, "payload": payload.decode()}) + "\n")
    print(f"wrote {len(WIRE_CASES)} messages to {GOLDEN}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
