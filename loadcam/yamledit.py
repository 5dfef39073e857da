"""Edit a few keys of one section of a vehicle YAML file in place, keeping everything else
(comments, order, other keys) byte for byte — what ``tune --save`` and ``calibrate --out``
write. Only a block section (``camera:`` on its own line, keys indented below it) is
edited; a key's value becomes one flow line (``[[fx, 0, cx], ...]``), a block list below it
is folded into that line, a missing key is added at the top of the section and a missing
section at the end of the file; an inline section (``camera: {fps: 60}``) is written out as
a block first. :func:`write_config_keys` re-parses the result and refuses
to write it unless it loads as the same config with just those keys changed."""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from loadcam.config import ConfigError, load_config, replace_section, to_dict

_KEY_LINE = re.compile(
    r"^(?P<indent>[ \t]+)(?P<key>[A-Za-z_][A-Za-z0-9_]*)[ \t]*:[ \t]*(?P<value>[^#\n]*?)"
    r"(?P<rest>[ \t]*(#.*)?)$"
)
_ITEM_LINE = re.compile(r"^([ \t]*)-[ \t]+[^#\s][^#\n]*(#.*)?\n?$")


def flow(value: Any) -> str:
    """A value as one YAML flow line: ``[1, 2]``, ``[[1.0, 0.0], [0.0, 1.0]]``, ``pinhole``."""
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    return text.removesuffix("\n...").removesuffix("...").strip()


def _as_block(line: str, section: str, name: str) -> list[str]:
    """``camera: {fps: 60}  # note`` as ``camera:  # note`` and one indented line per key."""
    try:
        data = yaml.safe_load(line)
    except yaml.YAMLError:
        data = None
    inner = data.get(section) if isinstance(data, dict) else None
    if not isinstance(inner, dict):
        raise ConfigError(f"{name}: the {section} section is written inline; edit it by hand")
    comment = line.split("#", 1)[1].rstrip("\n") if "#" in line else ""
    head = f"{section}:" + (f"  #{comment}" if comment else "") + "\n"
    return [head] + [f"  {k}: {flow(v)}\n" for k, v in inner.items()]


def set_keys(text: str, section: str, values: Mapping[str, Any], name: str = "config") -> str:
    """``text`` with ``section.<key>: value`` set for each of ``values``."""
    lines = text.splitlines(keepends=True)
    head = re.compile(rf"^{re.escape(section)}[ \t]*:")
    start = next((i for i, ln in enumerate(lines) if head.match(ln)), None)
    if start is not None and lines[start].split(":", 1)[1].split("#", 1)[0].strip():
        lines[start : start + 1] = _as_block(lines[start], section, name)
    if start is None:
        if lines and not lines[-1].endswith("\n"):
            lines[-1] += "\n"
        lines += [f"{section}:\n"] + [f"  {k}: {flow(v)}\n" for k, v in values.items()]
        return "".join(lines)
    end = next(
        (i for i in range(start + 1, len(lines)) if re.match(r"^[^\s#]", lines[i])), len(lines)
    )
    indent = "  "
    for i in range(start + 1, end):
        m = re.match(r"^([ \t]+)\S", lines[i])
        if m and not lines[i].lstrip().startswith("#"):
            indent = m.group(1)
            break
    todo = dict(values)
    i = start + 1
    while i < end:
        m = _KEY_LINE.match(lines[i].rstrip("\n"))
        if not m or m.group("indent") != indent or m.group("key") not in todo:
            i += 1
            continue
        key = m.group("key")
        items = 0
        if not m.group("value").strip():
            while i + 1 + items < end:  # a block list below the key: folded into one line
                item = _ITEM_LINE.match(lines[i + 1 + items])
                if item is None or len(item.group(1)) < len(indent):
                    break
                items += 1
            if items == 0:
                raise ConfigError(f"{name}:{i + 1}: {section}.{key} has no value; edit it by hand")
        newline = "\n" if lines[i + items].endswith("\n") else ""
        rest = m.group("rest")
        if rest.startswith("#"):  # "key:  # note": the spaces went with the colon
            rest = "  " + rest
        lines[i : i + 1 + items] = [f"{indent}{key}: {flow(todo.pop(key))}{rest}{newline}"]
        end -= items
        i += 1
    lines[start + 1 : start + 1] = [f"{indent}{k}: {flow(v)}\n" for k, v in todo.items()]
    return "".join(lines)


def write_config_keys(
    path: Path, section: str, values: Mapping[str, Any], *, template: Path | None = None
) -> None:
    """Write ``template`` (default: ``path`` itself; none: a new file) with the section's
    keys set, into ``path``, after checking it loads as the template's config with just
    those keys changed. Raises :class:`ConfigError` with the reason."""
    source = template if template is not None else path
    if source.exists():
        try:
            text = source.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(
                f"cannot read {source}: {getattr(exc, 'strerror', None) or exc}"
            ) from exc
        before = load_config(source)
    else:
        text, before = "", load_config(None)
    new_text = set_keys(text, section, values, str(source))
    expected = replace_section(before, section, values)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=str(path.parent))
    except OSError as exc:
        raise ConfigError(f"cannot write {path}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(new_text)
        if to_dict(load_config(tmp)) != to_dict(expected):
            raise ConfigError(f"{path}: the edited file does not parse back to the same config")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
