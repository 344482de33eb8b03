"""Firmware built with the real toolchain, run on the simulator: semantics, exact cycle
counts against the Cortex-M3/M4 TRM figures, SysTick, sleep, determinism and clock parity."""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.conftest import FIRMWARE_BUILD, ROOT, FirmwareRun

RunFirmware = Callable[..., FirmwareRun]
THUMB2_BOARDS = ("generic-m3", "generic-m4f")


def _host_reference(program: str) -> str:
    subprocess.run(["make", "-s", "-C", str(ROOT / "firmware"), f"BUILD={FIRMWARE_BUILD}",
                    f"host-{program}"], check=True)
    return subprocess.run([str(FIRMWARE_BUILD / "host" / program)], check=True,
                          capture_output=True, text=True).stdout


@pytest.mark.parametrize("board", ["generic-m0", "generic-m3", "generic-m4f"])
def test_instruction_semantics_match_a_host_compiled_reference(
        run_firmware: RunFirmware, board: str) -> None:
    run = run_firmware(board, "tests/semantics")
    assert run.result.exit_code == 0
    assert run.output == _host_reference("semantics")


def test_fpu_results_match_a_host_compiled_reference(run_firmware: RunFirmware) -> None:
    run = run_firmware("generic-m4f", "tests/fpu")
    assert run.result.exit_code == 0
    assert run.output == _host_reference("fpu")


# Each probe reads CYCCNT, runs one sequence, reads CYCCNT again. "empty" is the cost of
# the first CYCCNT load (2: a load not preceded by another load). Expected own costs are
# the TRM figures (ARM DDI 0337 / DDI 0439, instruction timing): ALU 1, LDR 2 or 1 when
# pipelined after another load/store, MUL 1, UDIV 2-12 (modelled as 12), taken branch
# 1+P with P = 2, BL 1+P, BX 1+P, PUSH/POP/LDM/STM 1+N.
CYCLE_FIGURES = {
    "empty": 2,
    "nop8": 2 + 8,
    "mov8": 2 + 8,
    "ldr4": 2 + 4 * 1,  # each LDR pipelines with the load before it: n loads cost n+1
    "ldr_alu": 2 + 1 + 1 + 2 + 1,  # the first LDR pipelines with the CYCCNT load
    "str4": 2 + 4 * 1,
    "mul4": 2 + 4,
    "udiv_small": 2 + 12,
    "udiv_large": 2 + 12,
    "branch_taken": 2 + 1 + 3,  # cmp, beq taken (1+P)
    "branch_not_taken": 2 + 1 + 1,  # cmp, beq not taken
    "bl_bx": 2 + 3 + 3,
    "push_pop4": 2 + 5 + 5,
    "ldm4": 2 + 5,
    "stm4": 2 + 5,
    # CYCCNT load 1 (pipelined), STR 1, STR to STIR 1, entry 12, handler literal load 2;
    # the handler's CYCCNT load reads at its first cycle.
    "irq_latency": 1 + 1 + 1 + 12 + 2,
    # The handler's CYCCNT load 2 (its address was just loaded), STR 1, BX LR 1+P = 3,
    # exception return 10; the interrupted code's CYCCNT load reads at its first cycle.
    "irq_exit_latency": 2 + 1 + 3 + 10,
}


@pytest.mark.parametrize("board", THUMB2_BOARDS)
def test_cycle_counts_of_known_sequences(run_firmware: RunFirmware, board: str) -> None:
    run = run_firmware(board, "tests/cycles")
    assert run.result.exit_code == 0
    measured = {k: int(v) for k, v in run.values().items() if k in CYCLE_FIGURES}
    assert measured == CYCLE_FIGURES


@pytest.mark.parametrize("board", THUMB2_BOARDS)
def test_systick_period_is_reload_plus_one(run_firmware: RunFirmware, board: str) -> None:
    run = run_firmware(board, "tests/systick")
    values = run.values()
    assert run.result.exit_code == 0
    assert values["ticks"] == "10" and values["reload"] == "9999"
    # Entry waits for the instruction boundary, so single periods jitter by the length
    # of the interrupted instruction (at most a taken branch, 3 cycles) around 10000.
    assert 10000 - 3 <= int(values["period_min"]) <= 10000 <= int(values["period_max"]) <= 10003
    assert run.cpu.scs.systick.wraps >= 10


@pytest.mark.parametrize("board", THUMB2_BOARDS)
def test_wfi_sleeps_to_the_next_tick_and_sleep_on_exit(run_firmware: RunFirmware,
                                                        board: str) -> None:
    run = run_firmware(board, "tests/wfi")
    values = run.values()
    assert run.result.exit_code == 0
    assert values["elapsed_ok"] == "1" and values["sleep_on_exit_ticks"] == "5"
    assert values["main_resumed"] == "1"
    # Asleep most of the time: far fewer instructions than cycles.
    assert run.result.instructions * 20 < run.result.cycles


# branch_exits: every kind of conditional branch ending a block, taken and not taken,
# where the inline clock charges the taken penalty in translated code.
PARITY_PROGRAMS = ["tests/semantics", "tests/cycles", "tests/branch_exits", "tests/systick",
                   "tests/wfi"]


@pytest.mark.parametrize("program", PARITY_PROGRAMS)
def test_native_and_python_clocks_give_identical_counts(run_firmware: RunFirmware,
                                                        program: str) -> None:
    native = run_firmware("generic-m3", program, clock_kind="native")
    python = run_firmware("generic-m3", program, clock_kind="python")
    assert native.cpu.clock.kind == "native" and python.cpu.clock.kind == "python"
    assert (native.result.cycles, native.result.instructions) == (
        python.result.cycles, python.result.instructions)
    assert native.output == python.output


@pytest.mark.parametrize("program", [*PARITY_PROGRAMS, "tests/exceptions", "tests/fpu"])
def test_inline_clock_and_block_hook_give_identical_counts(
        monkeypatch: pytest.MonkeyPatch, run_firmware: RunFirmware, program: str) -> None:
    # The inline clock (translated code charging blocks itself, on the rebuilt Unicorn)
    # against the native block hook: same cycles, instructions, output and registers.
    from cosim.iss.timing import clock

    inline = run_firmware("generic-m4f", program, clock_kind="native")
    monkeypatch.setenv(clock.INLINE_CLOCK_ENV_VAR, "0")
    hook = run_firmware("generic-m4f", program, clock_kind="native")
    if not inline.cpu.clock.inline:
        pytest.skip("this Unicorn build has no inline clock (scripts/build_unicorn.py)")
    assert not hook.cpu.clock.inline
    assert inline.result == hook.result
    assert inline.output == hook.output
    assert inline.cpu.registers() == hook.cpu.registers()


@pytest.mark.parametrize("program", ["tests/exceptions", "tests/exc_frames", "tests/fpu"])
def test_native_and_python_helpers_stack_identical_frames(run_firmware: RunFirmware,
                                                          program: str) -> None:
    # Nesting, tail-chaining, PSP, realignment and the extended FP frame, with the native
    # frames and TLB fill against their Python references (the Python clock selects them).
    native = run_firmware("generic-m4f", program, clock_kind="native")
    python = run_firmware("generic-m4f", program, clock_kind="python")
    assert native.cpu.engine.native and native.cpu.memory.native
    assert not python.cpu.engine.native and not python.cpu.memory.native
    assert native.result == python.result
    assert native.output == python.output
    assert native.cpu.registers() == python.cpu.registers()


@pytest.mark.parametrize("program", PARITY_PROGRAMS)
def test_two_runs_are_identical(run_firmware: RunFirmware, program: str) -> None:
    first = run_firmware("generic-m4f", program)
    second = run_firmware("generic-m4f", program)
    assert first.result == second.result
    assert first.output == second.output


def test_elf_paths_exist(firmware: Callable[[str, str], Path]) -> None:
    assert firmware("generic-m3", "tests/semantics").stat().st_size > 0


def test_python_clock_is_chosen_when_the_native_one_is_missing(
        monkeypatch: pytest.MonkeyPatch, run_firmware: RunFirmware) -> None:
    from cosim.iss.timing import clock

    monkeypatch.setattr(clock, "_native_library", lambda: None)
    monkeypatch.delenv(clock.CLOCK_ENV_VAR, raising=False)
    run = run_firmware("generic-m3", "tests/systick")
    assert run.cpu.clock.kind == "python" and run.result.exit_code == 0
    with pytest.raises(RuntimeError, match="native cycle clock is not built"):
        run_firmware("generic-m3", "tests/systick", clock_kind="native")
