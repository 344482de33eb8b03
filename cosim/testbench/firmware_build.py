"""Making a firmware program through firmware/Makefile, once per change of its sources.

A sweep or a test session builds the same testbench hundreds of times; asking make each
time (two processes, about 20 ms) cost a 20 ms disk seek more than its run. Make is asked
again only when a file under ``firmware/`` (every source, header, linker script and the
Makefiles) or the ELF itself has changed since the last make of that program.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
FIRMWARE_DIR = ROOT / "firmware"
FIRMWARE_BUILD = ROOT / "build" / "firmware"

_Fingerprint = tuple[tuple[str, int, int], ...]
_MADE: dict[Path, tuple[_Fingerprint, tuple[int, int] | None]] = {}  # ELF -> sources, ELF at make


class FirmwareBuildError(RuntimeError):
    """firmware/Makefile has no such program for the board, or building it failed."""


def make_program(program: str, board_name: str) -> Path:
    """Make ``program`` (``demos/damper``) for a board if it is stale; the ELF path."""
    elf = FIRMWARE_BUILD / board_name / f"{program}.elf"
    sources = _sources_fingerprint()
    made = _MADE.get(elf)
    if made is not None and made == (sources, _stamp(elf)):
        return elf
    make = ["make", "-s", "-C", str(FIRMWARE_DIR), f"BUILD={FIRMWARE_BUILD}"]
    listed = subprocess.run([*make, "list"], capture_output=True, text=True, check=False)
    if str(elf) not in listed.stdout.split():
        raise FirmwareBuildError(f"firmware/Makefile builds no program {program!r} for "
                                 f"board {board_name}")
    result = subprocess.run([*make, str(elf)], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise FirmwareBuildError(f"the build failed:\n{result.stderr.strip()}")
    # The sources as they were before make ran: a file edited during the build makes
    # the next call ask make again.
    _MADE[elf] = (sources, _stamp(elf))
    return elf


def _sources_fingerprint() -> _Fingerprint:
    """(path, mtime in ns, size) of every file under firmware/, sorted (about 1 ms)."""
    entries = []
    for folder, _dirs, files in os.walk(FIRMWARE_DIR):
        for name in files:
            path = os.path.join(folder, name)
            status = os.stat(path)
            entries.append((path, status.st_mtime_ns, status.st_size))
    return tuple(sorted(entries))


def _stamp(elf: Path) -> tuple[int, int] | None:
    try:
        status = elf.stat()
    except FileNotFoundError:
        return None
    return status.st_mtime_ns, status.st_size
