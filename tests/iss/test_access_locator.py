"""The access locator names the load or store of a block that made an MMIO access, from
the registers at the callback, and gives up (None) whenever the registers do not prove
it: the CPU then stops and replays the access instead."""

from __future__ import annotations

from unicorn import UC_ARCH_ARM, UC_MODE_THUMB, UC_PROT_ALL, Uc
from unicorn.arm_const import UC_ARM_REG_R0, UC_ARM_REG_R1, UC_ARM_REG_R2, UC_CPU_ARM_CORTEX_M3

from cosim.iss.access_locator import AccessLocator
from cosim.iss.timing.cost_model import BlockCost, BlockFlags

PERIPHERAL = 0x4000_0010
# str r1, [r0]; ldr r2, [r0, #4]; stmia r0!, {r1, r2}; bx lr
CODE = bytes.fromhex("0160 4268 06c0 7047")


def _locator() -> tuple[Uc, AccessLocator, BlockCost]:
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M3)
    uc.mem_map(0, 0x1000, UC_PROT_ALL)
    uc.mem_write(0x100, CODE)
    block = BlockCost(0x100, len(CODE), 8, 4, 0, BlockFlags(0), (0, 2, 4, 6), (0, 2, 4, 6), ())
    uc.reg_write(UC_ARM_REG_R0, PERIPHERAL)
    uc.reg_write(UC_ARM_REG_R1, 0x55)
    return uc, AccessLocator(uc), block


def test_the_only_store_is_named_when_its_registers_agree() -> None:
    _uc, locator, block = _locator()
    assert locator.locate(block, PERIPHERAL, True, 0x55) == 0x100


def test_a_store_of_another_value_is_not_claimed() -> None:
    # The STM also stores to [r0]: with another value written, only a replay can tell.
    _uc, locator, block = _locator()
    assert locator.locate(block, PERIPHERAL, True, 0x77) is None


def test_the_only_load_is_named_from_its_base_and_offset() -> None:
    _uc, locator, block = _locator()
    assert locator.locate(block, PERIPHERAL + 4, False) == 0x102
    assert locator.locate(block, PERIPHERAL + 8, False) is None


def test_decoded_blocks_are_forgotten_when_code_changes() -> None:
    uc, locator, block = _locator()
    assert locator.locate(block, PERIPHERAL, True, 0x55) == 0x100
    uc.mem_write(0x100, bytes.fromhex("4160"))  # str r1, [r0, #4]
    uc.reg_write(UC_ARM_REG_R2, 0)
    locator.forget()
    assert locator.locate(block, PERIPHERAL + 4, True, 0x55) == 0x100
