"""Firmware variables for the trace, read in one range or one by one: the values the
binding's own reads give (unsigned 32-bit words, IEEE float32)."""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.iss.board import load_board
from cosim.iss.cpu import Cpu
from cosim.iss.elf import ElfImage
from cosim.sync.recording import FirmwareVariables
from cosim.sync.trace import ChannelSpec, SignalKind, Trace

RAM = 0x20000000


@pytest.mark.parametrize("spread_bytes", [8, 4096])   # one range; too far apart for one
def test_words_and_floats_read_as_the_binding_reads_them(
        firmware: Callable[[str, str], Path], spread_bytes: int) -> None:
    cpu = Cpu(load_board("generic-m3"), ElfImage.load(firmware("generic-m3", "tests/lockstep")))
    trace = Trace(tick_hz=1)
    variables = FirmwareVariables(cpu)
    fields = [(RAM + 0x100, False, 0xFFFFFFFE), (RAM + 0x100 + spread_bytes, True, -1.25),
              (RAM + 0x104, False, 7)]
    for k, (address, is_float, value) in enumerate(fields):
        cpu.uc.mem_write(address, struct.pack("<f" if is_float else "<I", value))
        kind = SignalKind.REAL if is_float else SignalKind.INTEGER
        variables.add(trace.channel(ChannelSpec(f"fw.v{k}", kind, width_bits=1 if is_float
                                                else 32)), address, is_float)
    assert variables.read() == [0xFFFFFFFE, -1.25, 7]
    cpu.uc.mem_write(RAM + 0x104, struct.pack("<I", 8))
    assert variables.read()[2] == 8
    # The same word twice, and one overlapping it: read as the binding reads them.
    overlap = RAM + 0x102
    for address in (RAM + 0x104, overlap):
        variables.add(trace.channel(ChannelSpec(f"fw.a{address}", SignalKind.INTEGER,
                                                width_bits=32)), address, False)
    expected = int.from_bytes(bytes(cpu.uc.mem_read(overlap, 4)), "little")
    assert variables.read()[3:] == [8, expected]
