"""Shared test helpers. Network tests use loopback only, on ports picked free at run time."""

from __future__ import annotations

import os
import socket

import pytest
from hypothesis import settings

# Tests never assert wall-clock times (docs/DEVELOPING.md), and a per-example deadline is
# one: on a loaded host (or with `-n 2`) it fails tests whose logic is right.
settings.register_profile("loadcam", deadline=None)
settings.load_profile("loadcam")


# Under `pytest -n N` (pytest-xdist) worker gwK takes only ports in blocks of 256 numbered
# K (mod N), so two workers never hand out the same port; one process never hands one out
# twice. (Not parity: Linux gives bind(0) odd ports, leaving even ones to connect().)
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
_SLOTS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) if _WORKER.startswith("gw") else 1
_SLOT = int(_WORKER[2:]) % _SLOTS if _WORKER.startswith("gw") else 0
_HANDED_OUT: set[int] = set()


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (never a default port)."""
    port = 0
    for _ in range(1000):  # the kernel picks at random: about N tries per port
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            port = int(s.getsockname()[1])
        if (port // 256) % _SLOTS == _SLOT and port not in _HANDED_OUT:
            break
    _HANDED_OUT.add(port)
    return port


@pytest.fixture
def port() -> int:
    return free_port()
