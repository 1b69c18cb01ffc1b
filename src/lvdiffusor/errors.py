"""The error a user can cause: caught at the edge (CLI, stage) and shown as one line."""

from __future__ import annotations

from typing import Iterable


class LvdError(Exception):
    """An error in the user's input or environment, with a message that names the culprit."""


def os_error_line(err: OSError) -> str:
    """Returns what an OSError says in one line: the reason, then the file it concerns."""
    reason = err.strerror or str(err) or type(err).__name__
    return f"{reason}: {err.filename}" if err.filename else reason


# A name from the user's input (a scene id, a category) is shown in messages at most this long.
MAX_SHOWN_NAME = 60


def quote_id(name: str, limit: int = MAX_SHOWN_NAME) -> str:
    """Returns `name` as a message shows it: as it is when it is plain (printable, no surrounding
    blanks, at most `limit` characters), else quoted like repr, which escapes newlines and ANSI
    escapes, and cut to `limit` characters with the full length said.

    An id is the user's text: raw, a newline in it would split the one-line error, an escape
    would colour the terminal, and a 10 MB id would be echoed whole.
    """
    name = str(name)
    if name and len(name) <= limit and name.isprintable() and name == name.strip():
        return name
    if len(name) <= limit:
        return repr(name)
    head = repr(name[:limit])
    return f"{head[:-1]}...{head[-1]} ({len(name):,} characters)"


def quote_names(message: str, names: Iterable[str]) -> str:
    """Returns `message` with each of `names` that quote_id would change, where it appears as
    `scene NAME` or as its repr (how scene ids and categories are named), in its quote_id form.

    For the messages of layers that name a scene or a category as they are (the model's input
    checks, the simulator's): the command that shows them knows the names and quotes them.
    """
    unsafe = sorted({n for n in names if isinstance(n, str) and n and quote_id(n) != n}, key=len, reverse=True)
    for name in unsafe:
        shown = quote_id(name)
        message = message.replace(repr(name), shown).replace(f"scene {name}", f"scene {shown}")
    return message


# The seeds the commands take: torch's generator takes a signed 64-bit seed.
MAX_SEED = 2**63 - 1


def check_seed(seed: int, flag: str = "--seed") -> int:
    """Returns `seed`, or raises LvdError saying the valid range (0 to 2**63 - 1)."""
    if not 0 <= seed <= MAX_SEED:
        raise LvdError(f"{flag} must be 0 to 2**63 - 1, got {seed}")
    return seed
