"""The native exception take (``fr_take`` in cosim/iss/_frames.c: the mask registers, the
preemption test and the entry in one call) against the Python test and ``fr_enter``
(``COSIM_FASTIO=0``): the same decision, registers, stack and active list for every
combination of PRIMASK, BASEPRI, FAULTMASK, PRIGROUP, an active exception and the pending
one's priority."""

from __future__ import annotations

import itertools

import pytest
from unicorn import arm_const as arm

from cosim.iss.board import load_board
from cosim.iss.cpu import Cpu
from cosim.iss.fast_return import FASTIO_ENV_VAR

IRQ0, IRQ1 = 16, 17
STACK_TOP = 0x2000_1000
RETURN_ADDRESS = 0x0000_0124


def _core(monkeypatch: pytest.MonkeyPatch, mode: str) -> Cpu:
    monkeypatch.setenv(FASTIO_ENV_VAR, mode)
    cpu = Cpu(load_board("generic-m3"))
    if not cpu.engine.native:
        pytest.skip("_frames is not built")
    return cpu


def _take(cpu: Cpu, case: tuple[int, ...], read_pc: bool) -> tuple[object, ...]:
    primask, basepri, faultmask, prigroup, active, pending_priority, pending = case
    uc, state = cpu.uc, cpu.engine.state
    uc.reg_write(arm.UC_ARM_REG_MSP, STACK_TOP)
    uc.reg_write(arm.UC_ARM_REG_PC, RETURN_ADDRESS)
    uc.reg_write(arm.UC_ARM_REG_PRIMASK, primask)
    uc.reg_write(arm.UC_ARM_REG_BASEPRI, basepri)
    uc.reg_write(arm.UC_ARM_REG_FAULTMASK, faultmask)
    state.reset()
    state.prigroup = prigroup
    state.enabled_irqs.update({0, 1})
    state.set_priority(IRQ1, 0x40)
    state.set_priority(IRQ0, pending_priority)
    if active:
        state.active.append(IRQ1)
    state.pend(pending)
    masks = cpu.engine.masks()
    expected = state.preempting(*masks)
    taken = cpu.engine.take_preempting(None if read_pc else RETURN_ADDRESS)
    assert (taken[0] if taken else None) == expected
    if taken is not None:
        assert taken[2] == cpu.pc
    frame = bytes(uc.mem_read(STACK_TOP - 32, 32))
    return taken, cpu.registers(), frame, list(state.active), sorted(state.pending)


CASES = list(itertools.product((0, 1), (0, 0x20, 0x40, 0x80), (0, 1), (0, 6), (False, True),
                               (0x00, 0x20, 0x40, 0x60), (IRQ0, 3)))


@pytest.mark.parametrize("read_pc", [False, True])
def test_native_take_decides_and_enters_as_python_does(monkeypatch: pytest.MonkeyPatch,
                                                       read_pc: bool) -> None:
    native, python = _core(monkeypatch, "1"), _core(monkeypatch, "0")
    assert native.engine._native_take and not python.engine._native_take
    taken = 0
    for case in CASES:
        got, want = _take(native, case, read_pc), _take(python, case, read_pc)
        assert got == want, case
        taken += got[0] is not None
    assert 0 < taken < len(CASES)  # both outcomes were exercised
