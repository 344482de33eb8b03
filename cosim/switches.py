"""Environment switches: each native fast path can be turned off by a variable, to
compare it with the Python path it stands in for (every one gives the same results)."""

from __future__ import annotations

import os

OFF_VALUES = ("0", "off", "no", "false")


def switch_value(name: str, default: str = "1") -> str:
    """The variable ``name``, trimmed and lower-case, or ``default`` when unset."""
    return os.environ.get(name, default).strip().lower()


def switch_on(name: str, default: str = "1") -> bool:
    """Whether the switch ``name`` is on: set to anything but 0, off, no or false (in any
    case), or unset with ``default`` on."""
    return switch_value(name, default) not in OFF_VALUES
