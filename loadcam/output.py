"""What commands print and write for the user: the way to run loadcam again from this
shell, and the ``--report-json`` file."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

from loadcam.errors import CliError


def write_report_json(path: str | Path, data: object) -> None:
    """``--report-json PATH``: the report as indented JSON (parent folders made), then a
    "wrote PATH" line; an unwritable path is a :class:`CliError`."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    except OSError as exc:
        raise CliError(f"cannot write --report-json {p}: {exc.strerror or exc}") from exc
    print(f"wrote {p}")


def command_prefix() -> str:
    """How to run loadcam again from this shell, for commands printed to the user:
    ``loadcam`` when that is on PATH, else the entry point's path (``.venv/bin/loadcam``),
    else ``python -m loadcam``."""
    entry = Path(sys.executable).parent / "loadcam"
    on_path = shutil.which("loadcam")
    if on_path and entry.is_file() and Path(on_path).resolve() == entry.resolve():
        return "loadcam"
    if entry.is_file():
        rel = os.path.relpath(entry)
        return rel if not rel.startswith("..") else str(entry)
    return f"{sys.executable} -m loadcam"
