"""make_program asks make only when a firmware source or the ELF changed since its
last make; a Python metric's file is loaded once per version of the file."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

from cosim.testbench import firmware_build
from cosim.testbench.firmware_build import FirmwareBuildError, make_program
from cosim.testbench.metrics import load_function

MAKEFILE = """\
ELF := $(BUILD)/board/prog.elf
list:
\t@echo $(ELF)
$(ELF): prog.c
\t@mkdir -p $(dir $@)
\t@cp prog.c $@
"""


@pytest.fixture
def tree(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, list[list[str]]]:
    """A firmware folder with a one-rule Makefile, and the make commands run."""
    source = tmp_path / "firmware"
    source.mkdir()
    (source / "Makefile").write_text(MAKEFILE)
    (source / "prog.c").write_text("one\n")
    monkeypatch.setattr(firmware_build, "FIRMWARE_DIR", source)
    monkeypatch.setattr(firmware_build, "FIRMWARE_BUILD", tmp_path / "build")
    monkeypatch.setattr(firmware_build, "_MADE", {})
    commands: list[list[str]] = []
    real_run = subprocess.run

    def counting_run(command: list[str], **options: object) -> object:
        commands.append(command)
        return real_run(command, **options)  # type: ignore[call-overload]

    monkeypatch.setattr(firmware_build.subprocess, "run", counting_run)
    return source, commands


def test_make_runs_once_until_a_source_changes(tree: tuple[Path, list[list[str]]]) -> None:
    source, commands = tree
    elf = make_program("prog", "board")
    assert elf.read_text() == "one\n" and len(commands) == 2  # list, then the ELF
    assert make_program("prog", "board") == elf and len(commands) == 2
    (source / "prog.c").write_text("two, longer\n")
    assert make_program("prog", "board").read_text() == "two, longer\n"
    assert len(commands) == 4


def test_a_removed_or_touched_elf_is_made_again(tree: tuple[Path, list[list[str]]]) -> None:
    _source, commands = tree
    elf = make_program("prog", "board")
    elf.unlink()
    assert make_program("prog", "board").exists() and len(commands) == 4
    stamp = elf.stat().st_mtime_ns
    os.utime(elf, ns=(stamp + 1_000_000_000, stamp + 1_000_000_000))
    make_program("prog", "board")
    assert len(commands) == 6


def test_an_unknown_program_is_an_error_each_time(tree: tuple[Path, list[list[str]]]) -> None:
    for _ in range(2):
        with pytest.raises(FirmwareBuildError, match="no program 'other'"):
            make_program("other", "board")


def test_a_metric_file_is_loaded_once_per_version(tmp_path: Path) -> None:
    path = tmp_path / "figures.py"
    path.write_text("def figure(run):\n    return 1\n")
    first = load_function(tmp_path, "figures.py:figure", "here")
    assert load_function(tmp_path, "figures.py:figure", "here") is first
    path.write_text("def figure(run):\n    return 22\n")
    assert load_function(tmp_path, "figures.py:figure", "here")(None) == 22
