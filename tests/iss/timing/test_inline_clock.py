"""The inline clock bakes each block's cost into its translated code; a cost that
changes after translation must reach the code (figures in cycles)."""

from __future__ import annotations

import struct

import pytest
from unicorn import UC_ARCH_ARM, UC_MODE_THUMB, Uc
from unicorn import arm_const as arm

from cosim.iss.cpu import UNICORN_CPU_MODELS
from cosim.iss.timing.clock import INLINE_CLOCK_ENV_VAR, CycleClock, clock_for
from cosim.iss.timing.cost_model import CostModel, core_timing

CODE = 0x1000
DATA = 0x2000_0000
# A: [0x1000, 0x100a); the loop re-enters at its second load, so B: [0x1002, 0x100a)
# shares its end. In A the second load pipelines behind the first; in B it does not.
PROGRAM = (
    0x6801,  # 0x1000 ldr r1, [r0]
    0x6842,  # 0x1002 ldr r2, [r0, #4]
    0x3301,  # 0x1004 adds r3, #1
    0x42A3,  # 0x1006 cmp r3, r4
    0xD1FB,  # 0x1008 bne 0x1002
    0xBF00,  # 0x100a nop
)
END = CODE + 2 * len(PROGRAM) - 2  # the loop's end
# Unicorn drops the translations holding the byte before its `until` address at the end
# of every run: stopping after the nop keeps the loop's.
UNTIL = END + 2
LOOPS = 50


def _machine(inline: bool, monkeypatch: pytest.MonkeyPatch) -> tuple[Uc, CycleClock]:
    monkeypatch.setenv(INLINE_CLOCK_ENV_VAR, "1" if inline else "0")
    uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB)
    uc.ctl_set_cpu_model(UNICORN_CPU_MODELS["cortex-m3"])
    uc.mem_map(CODE, 0x1000)
    uc.mem_map(DATA, 0x1000)
    uc.mem_write(CODE, struct.pack(f"<{len(PROGRAM)}H", *PROGRAM))
    clock = clock_for(uc, CostModel(core_timing("cortex-m3", 0)), kind="native")
    if clock.inline != inline:
        pytest.skip("this Unicorn build has no inline clock (scripts/build_unicorn.py)")
    return uc, clock


def _run_loop(uc: Uc, clock: CycleClock, start: int) -> int:
    """Cycles of one run of the loop from ``start``, its exit's nop excluded."""
    before = clock.cycles
    uc.reg_write(arm.UC_ARM_REG_R0, DATA)
    uc.reg_write(arm.UC_ARM_REG_R3, 0)
    uc.reg_write(arm.UC_ARM_REG_R4, LOOPS)
    uc.emu_start(start | 1, UNTIL)
    clock.settle(UNTIL, stopped_at_block_entry=True)
    return clock.cycles - before - clock.costs.get(END, UNTIL - END).cycles


@pytest.mark.parametrize("inline", [True, False], ids=["inline", "hook"])
def test_a_cost_changed_after_translation_is_charged(
    inline: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    uc, clock = _machine(inline, monkeypatch)
    whole = clock.costs.get(CODE, END - CODE)
    alone = clock.costs.get(CODE + 2, END - CODE - 2)
    tail = whole.tail(CODE + 2, END)
    assert tail.cycles < alone.cycles  # the pipelined load: the test needs them to differ
    penalty = alone.taken_branch_penalty_cycles
    assert penalty == tail.taken_branch_penalty_cycles > 0

    first = _run_loop(uc, clock, CODE)  # translates B with its cost alone
    assert first == whole.cycles + (LOOPS - 1) * (alone.cycles + penalty)
    # A stop inside A at its second load: the tail Unicorn translates on resume is B's
    # (address, size), costed in A's context.
    clock.prepare_resume(CODE + 2, whole, until=END)
    again = _run_loop(uc, clock, CODE + 2)
    assert again == LOOPS * tail.cycles + (LOOPS - 1) * penalty
    clock.close()


@pytest.mark.parametrize("inline", [True, False], ids=["inline", "hook"])
def test_forgotten_costs_are_asked_again(inline: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    uc, clock = _machine(inline, monkeypatch)
    whole = clock.costs.get(CODE, END - CODE)
    first = _run_loop(uc, clock, CODE)
    clock.prepare_resume(CODE + 2, whole, until=END)
    _run_loop(uc, clock, CODE + 2)  # B translated again, at the tail's cost
    clock.forget_costs()  # the code changed (here: back to costing B on its own)
    instructions = clock.instructions
    assert _run_loop(uc, clock, CODE) == first
    loop = len(PROGRAM) - 1  # instructions in A; B has one fewer
    assert clock.instructions - instructions == loop + (LOOPS - 1) * (loop - 1) + 1
    clock.close()
