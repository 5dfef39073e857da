"""Shared test helpers. Network tests use loopback only, on ports picked free at run time."""

from __future__ import annotations

import socket

import pytest
from hypothesis import settings

# Tests never assert wall-clock times (docs/DEVELOPING.md), and a per-example deadline is
# one: on a loaded host (or with `-n 2`) it fails tests whose logic is right.
settings.register_profile("loadcam", deadline=None)
settings.load_profile("loadcam")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (never a default port)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def port() -> int:
    return free_port()
