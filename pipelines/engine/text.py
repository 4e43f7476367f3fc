"""How the engine words a message: below every other engine module, so that each can use it."""

from __future__ import annotations


def one_line(text: object) -> str:
    """``text`` on one line: its whitespace, newlines included, collapsed to single spaces."""
    return " ".join(str(text).split())
