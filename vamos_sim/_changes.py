"""What differs between the settings an output was made with and a command's own, in a few
words (``runs: 1 -> 2``): the ``changes`` that ``vamos_sim.outputs.prepare_output`` reports
when it refuses an output made with other settings."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

_MISSING = object()


def describe_changes(
    old: Mapping[str, Any] | None, new: Mapping[str, Any], *, limit: int = 3
) -> str | None:
    """None if ``old == new``; else ``"key: old -> new"`` for each value that differs (nested
    mappings by dotted path, ``train.max_epochs: 80 -> 2``), the first ``limit`` of them and
    how many more. old: the settings an output recorded (not a mapping: it recorded none)."""
    if old == new:
        return None
    if not isinstance(old, Mapping):
        return "it records no settings"
    diffs = list(_differences(old, new, ""))
    shown = ", ".join(diffs[:limit])
    return shown + (f" and {len(diffs) - limit} more" if len(diffs) > limit else "")


def _differences(old: Mapping[str, Any], new: Mapping[str, Any], prefix: str) -> Iterator[str]:
    for key in [*new, *(k for k in old if k not in new)]:
        a, b = old.get(key, _MISSING), new.get(key, _MISSING)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            yield from _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            yield f"{prefix}{key}: {_short(a)} -> {_short(b)}"


def _short(value: Any) -> str:
    """A value in a few characters: long strings (hashes, paths) cut to their first 12."""
    if value is _MISSING:
        return "(none)"
    if isinstance(value, str) and len(value) > 24:
        return repr(value[:12] + "...")
    text = repr(value)
    if len(text) > 40 and isinstance(value, list | tuple | dict):
        return f"({len(value)} entries)"
    return text
