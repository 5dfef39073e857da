"""The MSP error family: the only exceptions the MSP link lets escape."""

from __future__ import annotations


class MspError(Exception):
    """Base of every error the MSP link raises."""


class MspValueError(MspError, ValueError):
    """A value that cannot be sent or a message that cannot be built (e.g. RC out of range)."""


class MspDecodeError(MspError, ValueError):
    """A reply payload that does not hold the message it claims to be."""


class MspUrlError(MspError, ValueError):
    """A flight-controller URL that is not one of the accepted forms."""


class MspTimeout(MspError):
    """No matching reply within the timeout, after every retry. ``dropped`` says what the
    parser threw away meanwhile (e.g. ``frames dropped: 3 with a payload over the 4096-byte
    limit``): empty when the FC was silent, else it answered in frames loadcam refused."""

    def __init__(self, message: str, dropped: str = "") -> None:
        super().__init__(message)
        self.dropped = dropped


class MspLinkDown(MspError):
    """The link is down (port closed, socket reset); requests fail fast until it is back."""


class MspErrorReply(MspError):
    """The flight controller answered ``!``: it refused or does not know the command."""

    def __init__(self, command: int, name: str | None = None) -> None:
        self.command = command
        self.name = name or f"command {command}"
        super().__init__(
            f"flight controller refused {self.name} ({command}) with an MSP error reply"
        )
