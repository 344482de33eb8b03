"""Locators share their decoded blocks by code content: a new CPU with the same code
decodes nothing again, and other code at the same address is decoded afresh."""

from __future__ import annotations

from unicorn import UC_ARCH_ARM, UC_MODE_THUMB, UC_PROT_ALL, Uc
from unicorn.arm_const import UC_ARM_REG_R0, UC_ARM_REG_R1, UC_CPU_ARM_CORTEX_M3

from cosim.iss import access_locator
from cosim.iss.access_locator import AccessLocator
from cosim.iss.timing.cost_model import BlockCost, BlockFlags

PERIPHERAL = 0x4000_0010
STORE_AT_0 = bytes.fromhex("0160 7047")  # str r1, [r0]; bx lr
STORE_AT_4 = bytes.fromhex("4160 7047")  # str r1, [r0, #4]; bx lr


def _locator(code: bytes) -> tuple[AccessLocator, BlockCost]:
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.ctl_set_cpu_model(UC_CPU_ARM_CORTEX_M3)
    uc.mem_map(0, 0x1000, UC_PROT_ALL)
    uc.mem_write(0x200, code)
    uc.reg_write(UC_ARM_REG_R0, PERIPHERAL)
    uc.reg_write(UC_ARM_REG_R1, 0x55)
    block = BlockCost(0x200, len(code), 4, 2, 0, BlockFlags(0), (0, 2), (0, 2), ())
    return AccessLocator(uc), block


def test_a_second_cpu_reuses_the_decoding_and_other_code_is_decoded_again() -> None:
    access_locator._decoded.clear()
    first, block = _locator(STORE_AT_0)
    assert first.locate(block, PERIPHERAL, True, 0x55) == 0x200
    decoded = access_locator._decoded[(0x200, STORE_AT_0)]
    second, block = _locator(STORE_AT_0)
    assert second.candidates(block, True)[0] is decoded[0]
    assert second.locate(block, PERIPHERAL, True, 0x55) == 0x200
    other, block = _locator(STORE_AT_4)
    assert other.locate(block, PERIPHERAL, True, 0x55) is None
    assert other.locate(block, PERIPHERAL + 4, True, 0x55) == 0x200
    assert len(access_locator._decoded) == 2
