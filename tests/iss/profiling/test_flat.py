"""The flat profile and line annotation: exact sums, known rows, identical clocks."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.analog.models.rlc_lowpass import RlcLowPass
from cosim.iss.board import load_board
from cosim.iss.cpu import Cpu
from cosim.iss.elf import ElfImage
from cosim.iss.profiling import EXCEPTION_ROW, SLEEP_ROW, FunctionProfile, Profiler
from cosim.sync.simulation import Simulation

from .conftest import ProfiledRun


def _control_loop(elf: Path, clock_kind: str | None, until_s: float) -> Profiler:
    sim = Simulation("generic-m3", elf, RlcLowPass(),
                     wiring={"DAC0.out": "v_in", "ADC0.ch0": "v_out"},
                     console=lambda _text: None, clock_kind=clock_kind)
    profiler = Profiler(sim.cpu)
    profiler.enable()
    sim.run(until_s=until_s)
    return profiler


def _assert_adds_up(profiler: Profiler) -> list[FunctionProfile]:
    rows = profiler.flat_profile()
    cpu = profiler.cpu
    assert sum(r.instructions for r in rows) == cpu.instructions
    assert sum(r.cycles for r in rows) == cpu.cycles
    assert sum(profiler.counts().executions.values()) == cpu.instructions
    return rows


def test_profile_target_adds_up_and_rows_are_exact(
        profile_target: Callable[..., ProfiledRun]) -> None:
    run = profile_target()
    rows = {r.name: r for r in _assert_adds_up(run.profiler)}
    known = rows["known_cost"]
    assert (known.calls, known.instructions, known.cycles) == (50, 50 * 11, 50 * 13)
    # spin(100): 4n + 2 cycles and 2n + 2 instructions per call, 20 calls.
    assert (rows["spin"].calls, rows["spin"].instructions, rows["spin"].cycles) == (
        20, 20 * 202, 20 * 402)
    ticks = run.cpu.read_words("ticks")[0]
    assert rows["SysTick_Handler"].calls == ticks > 0
    # Entry 12 and return 10 cycles per SysTick, nothing else is an exception.
    assert rows[EXCEPTION_ROW].cycles == ticks * (12 + 10)
    assert rows[EXCEPTION_ROW].instructions == 0
    assert abs(sum(r.percent_of_cycles for r in rows.values()) - 100.0) < 1e-9


def test_rows_sorted_by_cycles_then_name(profile_target: Callable[..., ProfiledRun]) -> None:
    rows = profile_target().profiler.flat_profile()
    assert rows == sorted(rows, key=lambda r: (-r.cycles, r.name))


def test_compute_adds_up_at_a_cycle_limit(firmware: Callable[[str, str], Path]) -> None:
    # A cycle limit stops inside blocks: the partial blocks must be accounted exactly.
    cpu = Cpu(load_board("generic-m3"),
              ElfImage.load(firmware("generic-m3", "examples/compute")),
              console=lambda _text: None)
    profiler = Profiler(cpu)
    profiler.enable()
    for limit in (1_000_003, 2_000_011, 3_000_017):
        cpu.run(until_cycles=limit)
        assert limit <= cpu.cycles < limit + 16  # the instruction boundary at or after it
        _assert_adds_up(profiler)


def test_single_steps_add_up(firmware: Callable[[str, str], Path]) -> None:
    cpu = Cpu(load_board("generic-m3"),
              ElfImage.load(firmware("generic-m3", "tests/profile_target")),
              console=lambda _text: None)
    profiler = Profiler(cpu)
    profiler.enable()
    for _ in range(40):
        cpu.step()
        _assert_adds_up(profiler)
    cpu.run(until_cycles=10_000_000)
    _assert_adds_up(profiler)


def test_control_loop_with_plant_adds_up(firmware: Callable[[str, str], Path]) -> None:
    # Timed peripheral accesses stop and replay inside blocks; the core also sleeps.
    profiler = _control_loop(firmware("generic-m3", "examples/control_loop"), None, 0.01)
    rows = {r.name: r for r in _assert_adds_up(profiler)}
    assert rows[SLEEP_ROW].cycles > 0 and rows[EXCEPTION_ROW].cycles > 0
    assert rows["IRQ0_Handler"].calls > 0
    fast_return = profiler.cpu.fast_return
    if fast_return is not None:  # profiling keeps the native exception return
        assert fast_return.served() > 0


@pytest.mark.parametrize("inline", ["1", "0"], ids=["inline-clock", "block-hook"])
def test_native_and_python_clocks_give_identical_profiles(
        profile_target: Callable[..., ProfiledRun],
        firmware: Callable[[str, str], Path], monkeypatch: pytest.MonkeyPatch,
        inline: str) -> None:
    # The native clock counts in translated code (the inline clock, on the rebuilt
    # Unicorn) or in its profiled block hook; both must match the Python clock.
    from cosim.iss.timing.clock import INLINE_CLOCK_ENV_VAR

    monkeypatch.setenv(INLINE_CLOCK_ENV_VAR, inline)
    native, python = profile_target("native"), profile_target("python")
    assert native.profiler.flat_profile() == python.profiler.flat_profile()
    assert native.profiler.counts().cycles == python.profiler.counts().cycles
    for name in ("main", "fact"):
        assert native.profiler.annotate(name) == python.profiler.annotate(name)
    elf = firmware("generic-m3", "examples/control_loop")
    assert (_control_loop(elf, "native", 0.003).flat_profile()
            == _control_loop(elf, "python", 0.003).flat_profile())


@pytest.mark.parametrize("inline", ["1", "0"], ids=["inline-clock", "block-hook"])
def test_taken_branch_penalties_profiled_alike(
        firmware: Callable[[str, str], Path], monkeypatch: pytest.MonkeyPatch,
        inline: str) -> None:
    # Each conditional branch ending a block, in thread and handler mode: the inline clock
    # counts its taken penalty on the branch's taken path, into the block's own record.
    from cosim.iss.timing.clock import INLINE_CLOCK_ENV_VAR

    monkeypatch.setenv(INLINE_CLOCK_ENV_VAR, inline)
    elf = ElfImage.load(firmware("generic-m3", "tests/branch_exits"))
    profiles = []
    for clock_kind in ("native", "python"):
        cpu = Cpu(load_board("generic-m3"), elf, console=lambda _text: None,
                  clock_kind=clock_kind)
        profiler = Profiler(cpu)
        profiler.enable()
        assert cpu.run(until_cycles=1_000_000).exit_code == 0
        profiles.append((_assert_adds_up(profiler), profiler.annotate("be_thread"),
                         profiler.annotate("SVC_Handler")))
        if clock_kind == "native" and cpu.clock.inline != (inline == "1"):
            pytest.skip("this Unicorn build has no inline clock (scripts/build_unicorn.py)")
    assert profiles[0] == profiles[1]


def test_deterministic(profile_target: Callable[..., ProfiledRun]) -> None:
    first, second = profile_target(), profile_target()
    assert first.profiler.flat_profile() == second.profiler.flat_profile()
    assert first.profiler.annotate("main") == second.profiler.annotate("main")


def test_annotate_sums_to_the_function_row(profile_target: Callable[..., ProfiledRun]) -> None:
    run = profile_target()
    rows = {r.name: r for r in run.profiler.flat_profile()}
    for name in ("main", "fact", "spin", "SysTick_Handler"):
        lines = run.profiler.annotate(name)
        assert sum(line.instructions for line in lines) == rows[name].instructions
        assert sum(line.cycles for line in lines) == rows[name].cycles
    fact_lines = run.profiler.annotate("fact")
    assert all(line.file is not None and line.file.endswith("profile_target.c")
               for line in fact_lines)
    assert [line.line for line in fact_lines] == sorted(line.line or 0 for line in fact_lines)
    with pytest.raises(KeyError):
        run.profiler.annotate("no_such_function")


def test_reset_restarts_the_profile(profile_target: Callable[..., ProfiledRun]) -> None:
    run = profile_target()
    run.cpu.reset()
    assert run.profiler.flat_profile() == []
    run.cpu.run(until_cycles=10_000_000)
    _assert_adds_up(run.profiler)


def test_profiling_changes_no_count(firmware: Callable[[str, str], Path]) -> None:
    elf = firmware("generic-m3", "examples/compute")

    def run(toggle: bool) -> tuple[int, int]:
        cpu = Cpu(load_board("generic-m3"), ElfImage.load(elf), console=lambda _text: None)
        profiler = Profiler(cpu)
        if toggle:
            profiler.enable()  # the profiled hook replaces the plain one, and back
            cpu.run(until_cycles=500_000)
            _assert_adds_up(profiler)
            profiler.disable()
        result = cpu.run(until_cycles=2_000_000)
        return result.cycles, result.instructions

    assert run(True) == run(False)
