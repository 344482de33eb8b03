"""The TLB fill policy (flash read/execute, SRAM read/write until code runs from it),
native and Python alike: code fetched from SRAM stays executable and a store into it is
seen by the next execution (self-modifying code)."""

from __future__ import annotations

import pytest
from unicorn import UC_ARCH_ARM, UC_MODE_THUMB, Uc
from unicorn.arm_const import UC_ARM_REG_R0, UC_ARM_REG_R2, UC_ARM_REG_R3, UC_CPU_ARM_CORTEX_M3

from cosim.iss.board import load_board
from cosim.iss.memory_map import MemoryMap, _native_fill_library

SRAM_CODE = 0x2000_0000
MOVS_R0 = 0x2000  # movs r0, #imm8
STRH_R2_AT_R3 = 0x801A  # strh r2, [r3, #0]

IMPLEMENTATIONS = [pytest.param(False, id="python"),
                   pytest.param(None, id="native", marks=pytest.mark.skipif(
                       _native_fill_library() is None, reason="native TLB fill not built"))]


def _machine(native: bool | None) -> tuple[Uc, MemoryMap]:
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M3)
    memory = MemoryMap(uc, load_board("generic-m3"), native=native)
    uc.mem_write(0x0, STRH_R2_AT_R3.to_bytes(2, "little") + b"\x00\xbf")
    return uc, memory


def _run_sram_code(uc: Uc) -> int:
    uc.emu_start(SRAM_CODE | 1, SRAM_CODE + 2)
    return int(uc.reg_read(UC_ARM_REG_R0))


@pytest.mark.parametrize("native", IMPLEMENTATIONS)
def test_code_in_sram_runs_and_sees_its_own_modification(native: bool | None) -> None:
    uc, memory = _machine(native)
    assert memory.native is (native is None)
    uc.mem_write(SRAM_CODE, (MOVS_R0 | 1).to_bytes(2, "little") + b"\x00\xbf")
    assert _run_sram_code(uc) == 1
    assert memory.is_executable_sram_page(SRAM_CODE)
    assert not memory.is_executable_sram_page(SRAM_CODE + 0x400)
    # The firmware (running from flash) rewrites the instruction: movs r0, #2.
    uc.reg_write(UC_ARM_REG_R2, MOVS_R0 | 2)
    uc.reg_write(UC_ARM_REG_R3, SRAM_CODE)
    uc.emu_start(0x1, 0x2)
    assert _run_sram_code(uc) == 2
    assert memory.fills >= 3  # SRAM fetch, flash fetch, SRAM store at least


@pytest.mark.parametrize("native", IMPLEMENTATIONS)
def test_data_pages_stay_off_the_executable_set(native: bool | None) -> None:
    uc, memory = _machine(native)
    uc.reg_write(UC_ARM_REG_R2, 0x1234)
    uc.reg_write(UC_ARM_REG_R3, SRAM_CODE + 0x800)
    uc.emu_start(0x1, 0x2)
    assert int.from_bytes(uc.mem_read(SRAM_CODE + 0x800, 2), "little") == 0x1234
    assert not memory.is_executable_sram_page(SRAM_CODE + 0x800)


@pytest.mark.parametrize("native", IMPLEMENTATIONS)
def test_the_engine_keeps_its_fill_alive(native: bool | None) -> None:
    # Unicorn keeps calling the fill after the caller drops its MemoryMap.
    import gc

    uc, _memory = _machine(native)
    del _memory
    gc.collect()
    uc.mem_write(SRAM_CODE, (MOVS_R0 | 3).to_bytes(2, "little") + b"\x00\xbf")
    assert _run_sram_code(uc) == 3
