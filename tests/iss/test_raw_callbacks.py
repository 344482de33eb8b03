"""Callbacks registered with libunicorn directly: values pass both ways, and an exception
raised inside one stops the emulation and comes out after emu_start, as the binding's own
guard does."""

from __future__ import annotations

import struct

import pytest
from unicorn import UC_ARCH_ARM, UC_MODE_THUMB, Uc
from unicorn import arm_const as arm

from cosim.iss.raw_callbacks import RawCallbacks

CODE = 0x0000_0000
RAM = 0x2000_0000
MMIO = 0x4000_0000
# Thumb: ldr r0,[r1] ; str r2,[r3,#4] ; adds r4,#1 ; svc 0 ; nop
PROGRAM = struct.pack("<5H", 0x6808, 0x605A, 0x3401, 0xDF00, 0xBF00)
END = CODE + len(PROGRAM)


def _engine() -> Uc:
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M3)
    uc.mem_map(CODE, 0x1000)
    uc.mem_write(CODE, PROGRAM)
    for register, value in ((arm.UC_ARM_REG_R1, MMIO + 8), (arm.UC_ARM_REG_R2, 0xCAFE),
                            (arm.UC_ARM_REG_R3, MMIO), (arm.UC_ARM_REG_R4, 0)):
        uc.reg_write(register, value)
    return uc


def test_reads_writes_and_interrupts_reach_their_callbacks() -> None:
    uc = _engine()
    callbacks = RawCallbacks(uc)
    seen: list[tuple[object, ...]] = []

    def read(offset: int, size: int, user: int) -> int:
        seen.append(("read", offset, size, user))
        return 0x1234_5678

    def write(offset: int, size: int, value: int, user: int) -> None:
        seen.append(("write", offset, size, value, user))

    callbacks.map_mmio(MMIO, 0x1000, read, write, MMIO)
    callbacks.add_interrupt_hook(lambda number: seen.append(("interrupt", number)))
    uc.emu_start(CODE | 1, END)
    callbacks.raise_error()
    assert seen == [("read", 8, 4, MMIO), ("write", 4, 4, 0xCAFE, MMIO), ("interrupt", 2)]
    assert uc.reg_read(arm.UC_ARM_REG_R0) == 0x1234_5678


def test_an_exception_in_a_callback_stops_the_run_and_is_raised_once() -> None:
    uc = _engine()
    callbacks = RawCallbacks(uc)

    def read(_offset: int, _size: int, _user: int) -> int:
        raise ValueError("plant diverged")

    callbacks.map_mmio(MMIO, 0x1000, read, lambda *_args: None, MMIO)
    uc.emu_start(CODE | 1, END)
    assert uc.reg_read(arm.UC_ARM_REG_R4) == 0  # stopped before the rest of the code
    with pytest.raises(ValueError, match="plant diverged"):
        callbacks.raise_error()
    callbacks.raise_error()  # raised once, then forgotten
