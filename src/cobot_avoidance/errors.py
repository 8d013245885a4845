"""Errors raised at the library boundary for a user's mistake.

Every user-facing check raises :class:`InputError`, whose message is one line of the form
``<field>: <what is wrong> (<what is allowed>)`` so that the command line can print it as is
(``error: ...``) and exit with status 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class InputError(ValueError):
    """A user-supplied value is malformed.

    Attributes:
        field: Dotted name of the offending field, e.g. ``"obstacles[1].radius"``.
        problem: What is wrong with the value.
        allowed: What would be accepted.
    """

    def __init__(self, field: str, problem: str, allowed: str = ""):
        self.field = field
        self.problem = problem
        self.allowed = allowed
        msg = f"{field}: {problem}"
        if allowed:
            msg += f" ({allowed})"
        super().__init__(msg)


def suggest(name: str, valid: Iterable[str]) -> str:
    """Text naming the valid choices, with the nearest one first when there is one."""
    valid = sorted(valid)
    close = difflib.get_close_matches(name, valid, n=1)
    hint = f"did you mean '{close[0]}'? " if close else ""
    return hint + "valid: " + ", ".join(valid)


def kind_of(value: object) -> str:
    """The TOML name of a parsed value's type (``"string"``, ``"boolean"``, ``"array"``…), for messages."""
    return {bool: "boolean", str: "string", list: "array", tuple: "array", dict: "table", int: "integer",
            float: "float", type(None): "nothing"}.get(type(value), type(value).__name__)
