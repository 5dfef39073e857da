"""Reading a flight controller that may answer oddly, one line per odd answer.

``loadcam fc-info`` and ``loadcam doctor`` ask many read commands; firmware of another
release or variant refuses some (``!``), sends some shorter than loadcam's layout, or
sends a frame the parser must drop (over ``fc.max_payload``, bad checksum), and a link
can answer with a reply to another command. :class:`ReplyReader` turns each of those into
a one-line problem naming the command, counts it by kind, and lets the command go on.
After a reply that did not come at all (silence, not a dropped frame) it stops asking:
each further query would wait the whole timeout for an FC that stopped answering.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from typing import TypeVar

from loadcam.msp.errors import MspDecodeError, MspErrorReply, MspTimeout

T = TypeVar("T")

KINDS = ("refused", "short", "dropped", "missing", "not asked")


class ReplyReader:
    """``get(name, fn)``: ``fn()`` or None with the reason in :attr:`problems`."""

    def __init__(self) -> None:
        self.problems: list[str] = []
        self.kinds: Counter[str] = Counter()
        self.refused: set[str] = set()  # names the FC answered with an MSP error
        self._silent = ""

    def get(self, name: str, fn: Callable[[], T]) -> T | None:
        if self._silent:
            self._add("not asked", f"{name}: not asked ({self._silent})")
            return None
        try:
            return fn()
        except MspErrorReply as exc:
            self.refused.add(name)
            self._add("refused", str(exc))
        except MspDecodeError as exc:
            self._add("short", str(exc))
        except MspTimeout as exc:
            if exc.dropped:
                self._add("dropped", str(exc))
            else:
                self._add("missing", str(exc))
                self._silent = f"the FC stopped answering at {name}"
        return None

    def call(self, name: str, fn: Callable[[], object]) -> bool:
        """Like :meth:`get` for a command whose answer carries nothing (a write): whether
        it was answered as it should be."""
        before = len(self.problems)
        self.get(name, fn)
        return len(self.problems) == before

    def excuse_refusal(self, name: str) -> None:
        """The last problem was ``name`` refused by a firmware known not to have it: not odd."""
        if name in self.refused and self.problems and self.kinds["refused"]:
            self.problems.pop()
            self.kinds["refused"] -= 1
            self.refused.discard(name)

    @property
    def last(self) -> str:
        return self.problems[-1] if self.problems else ""

    def _add(self, kind: str, text: str) -> None:
        self.kinds[kind] += 1
        self.problems.append(text)

    def summary(self) -> str:
        """``2 odd replies: 1 refused, 1 short`` (empty when there were none)."""
        n = len(self.problems)
        if not n:
            return ""
        parts = ", ".join(f"{self.kinds[k]} {k}" for k in KINDS if self.kinds[k])
        return f"{n} odd {'reply' if n == 1 else 'replies'}: {parts}"
