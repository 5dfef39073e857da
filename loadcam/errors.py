"""The base errors every layer may raise; nothing here imports the rest of loadcam."""

from __future__ import annotations


class CliError(Exception):
    """A reason to stop a command with a one-line message and a non-zero exit (exit 2)."""


class ConfigError(ValueError):
    """A configuration value that is not allowed; the message names key, value and rule."""


class MessageError(ValueError):
    """A bus message that cannot be used; ``reason`` is a short counter name."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
