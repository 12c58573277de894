"""Text from files and folders made safe to show: names and values a scene
or a mesh brings (a render farm's, not the user's) reach a terminal only
escaped and, in messages, short."""

from __future__ import annotations


def is_count(text: str) -> bool:
    """Whether `text` is a whole number written in ASCII digits: what
    int() reads. str.isdigit() alone also takes '²' and other Unicode
    digits, on which int() fails."""
    return text.isascii() and text.isdigit()


def quoted(text: str, limit: int = 40) -> str:
    """`text` as a short, escaped token for a message: at most `limit`
    characters inside the quotes (escaped first, then cut), so no control
    character or escape sequence reaches a terminal."""
    escaped = ascii(str(text))[1:-1]
    return "'" + (escaped if len(escaped) <= limit else escaped[:limit] + "...") + "'"


def printable(text: str) -> str:
    """`text` whole, with every non-printable character escaped: lines
    that quote names from files or folders (a render farm's, not the
    user's) never reach a terminal as a control sequence."""
    return "".join(c if c.isprintable() else ascii(c)[1:-1] for c in str(text))


def display(text: str, limit: int = 40) -> str:
    """`text` as written when it is short and printable, else `quoted`."""
    text = str(text)
    return text if text.isprintable() and len(text) <= limit else quoted(text, limit)
