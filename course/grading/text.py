"""Text that comes from a submission, made safe to show: clipped, and escaped where it could
crash a writer or fool a reader (no numpy here: the grader's command line imports it)."""

from __future__ import annotations

import re


def clip(text: str, limit: int = 200) -> str:
    """At most ``limit`` characters of ``text`` (names and messages from a submission are unbounded)."""
    text = str(text)
    return text if len(text) <= limit else text[: limit - 3] + "..."


_UNPRINTABLE = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u200b-\u200f\u202a-\u202e\u2066-\u2069\ufeff\ud800-\udfff]")


def printable(text: str, limit: int | None = None) -> str:
    """``text`` safe to print, write as UTF-8 and show: control characters (ANSI escapes), lone
    surrogates and bidirectional overrides become ``\\xNN`` / ``\\uNNNN`` escapes; newlines and tabs stay."""
    text = str(text) if limit is None else clip(text, limit)
    return _UNPRINTABLE.sub(lambda m: f"\\x{ord(m.group()):02x}" if ord(m.group()) < 0x100 else f"\\u{ord(m.group()):04x}", text)
