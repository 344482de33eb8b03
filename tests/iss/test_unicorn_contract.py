"""What cosim relies on from the Unicorn library it runs on, checked on the installed one:
the stock wheel, or the build with cosim's changes (scripts/unicorn_patch.py) that
``make setup`` installs."""

from __future__ import annotations

import os
import struct
import sys
from pathlib import Path

import pytest
from unicorn import UC_ARCH_ARM, UC_MODE_THUMB, Uc
from unicorn import arm_const as arm

from cosim.iss.unicorn_calls import unicorn_patch_level

CODE = 0x0000_0000
RAM = 0x2000_0000
MMIO = 0x4000_0000
# Thumb: str r2,[r3] ; ldr r0,[r1] ; str r2,[r3,#4] ; adds r4,#1 ; nop
PROGRAM = struct.pack("<5H", 0x601A, 0x6808, 0x605A, 0x3401, 0xBF00)
LOAD_PC = CODE + 2
END = CODE + len(PROGRAM)


def _loaded_m3() -> Uc:
    """A Cortex-M3 with PROGRAM in its code memory and a page of RAM."""
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.ctl_set_cpu_model(arm.UC_CPU_ARM_CORTEX_M3)
    uc.mem_map(CODE, 0x1000)
    uc.mem_map(RAM, 0x1000)
    uc.mem_write(CODE, PROGRAM)
    return uc


def test_setup_installed_unicorn_with_cosims_changes() -> None:
    if os.environ.get("COSIM_STOCK_UNICORN") == "1":
        pytest.skip("COSIM_STOCK_UNICORN=1 keeps the stock wheel")
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
    from unicorn_patch import PATCH_LEVEL

    assert unicorn_patch_level() == PATCH_LEVEL


def test_a_stop_in_an_mmio_callback_leaves_at_the_access_which_reruns_on_resume() -> None:
    # The stop-and-replay timing of DESIGN.md: the store before the access has happened,
    # the access and everything after it have not, and resuming reruns the access.
    uc = _loaded_m3()
    reads: list[int] = []

    def on_read(uc: Uc, offset: int, _size: int, _user: object) -> int:
        reads.append(offset)
        if len(reads) == 1:
            uc.emu_stop()
            return 0
        return 0x1234_5678

    uc.mmio_map(MMIO, 0x1000, on_read, None, lambda *_args: None, None)
    for register, value in ((arm.UC_ARM_REG_R0, 0xDEAD), (arm.UC_ARM_REG_R1, MMIO + 8),
                            (arm.UC_ARM_REG_R2, 0xCAFE), (arm.UC_ARM_REG_R3, RAM),
                            (arm.UC_ARM_REG_R4, 0)):
        uc.reg_write(register, value)

    uc.emu_start(CODE | 1, END)
    assert uc.reg_read(arm.UC_ARM_REG_PC) == LOAD_PC
    assert uc.reg_read(arm.UC_ARM_REG_R0) == 0xDEAD
    assert struct.unpack("<2I", uc.mem_read(RAM, 8)) == (0xCAFE, 0)
    assert uc.reg_read(arm.UC_ARM_REG_R4) == 0

    uc.emu_start(LOAD_PC | 1, END)
    assert reads == [8, 8]
    assert uc.reg_read(arm.UC_ARM_REG_R0) == 0x1234_5678
    assert struct.unpack("<2I", uc.mem_read(RAM, 8)) == (0xCAFE, 0xCAFE)
    assert uc.reg_read(arm.UC_ARM_REG_R4) == 1


def test_an_unmapped_load_stops_at_the_loading_instruction() -> None:
    uc = _loaded_m3()
    uc.reg_write(arm.UC_ARM_REG_R1, 0x6000_0000)  # nothing mapped there
    uc.reg_write(arm.UC_ARM_REG_R3, RAM)
    with pytest.raises(Exception, match="UNMAPPED"):
        uc.emu_start(CODE | 1, END)
    assert uc.reg_read(arm.UC_ARM_REG_PC) == LOAD_PC
