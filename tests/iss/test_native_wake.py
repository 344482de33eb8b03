"""The native wake (cosim/iss/_wake.c): the sleep-wake cycle of the 10 kHz control loop
served in C gives exactly what the Python run loop gives (``COSIM_NATIVE_WAKE=0``).

Compared on every run: cycles, instructions, sleep and exception cycles, the timer's
update cycles and registers, every ADC sample and DAC write, the plant's state and
counters, the core registers; with traces, every channel's ticks and values (the IRQ
entries and exits among them); with a console, what the firmware printed.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from cosim.analog.models.rlc_lowpass import RlcLowPass
from cosim.iss.native_wake import WAKE_ENV_VAR, _wake_library
from cosim.iss.peripherals.adc import Adc
from cosim.iss.peripherals.dac import Dac
from cosim.iss.peripherals.timer import BasicTimer
from cosim.iss.run_outcome import StopKind
from cosim.switches import switch_on
from cosim.sync.native_plant import fastio_library
from cosim.sync.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
from elf_patch import patched_copy  # noqa: E402

Firmware = Callable[[str, str], Path]
CONTROL_LOOP = ROOT / "build" / "firmware" / "generic-m3" / "examples" / "control_loop.elf"
LOOP_WIRING = {"DAC0.out": "v_in", "ADC0.ch0": "v_out"}

pytestmark = pytest.mark.skipif(
    _wake_library() is None or fastio_library() is None or not switch_on("COSIM_FASTIO"),
    reason="_wake or _fastio is not built, or COSIM_FASTIO=0 turns the native paths off")


@pytest.fixture(scope="module")
def control_loop(firmware: Firmware) -> Path:
    firmware("generic-m3", "tests/lockstep")  # builds the firmware tree, examples too
    assert CONTROL_LOOP.exists()
    return CONTROL_LOOP


def _simulation(monkeypatch: pytest.MonkeyPatch, wake: str, elf: Path,
                **options: Any) -> Simulation:
    monkeypatch.setenv(WAKE_ENV_VAR, wake)
    options.setdefault("console", lambda _text: None)
    sim = Simulation("generic-m3", elf, RlcLowPass(), wiring=LOOP_WIRING, **options)
    assert (sim.cpu.wake is not None) == (wake == "1")
    return sim


def _observed(sim: Simulation) -> dict[str, Any]:
    adc, dac, timer = sim.devices["ADC0"], sim.devices["DAC0"], sim.devices["TIM0"]
    assert isinstance(adc, Adc) and isinstance(dac, Dac) and isinstance(timer, BasicTimer)
    runner, clock = sim.runner, sim.cpu.clock
    assert runner is not None
    return {
        "counts": (sim.cpu.cycles, sim.cpu.instructions, clock.sleep_cycles,
                   clock.exception_cycles),
        "timer": (list(timer.updates), timer.dump(sim.cpu.cycles),
                  timer.count_at(sim.cpu.cycles)),
        "adc": list(adc.samples), "dac": list(dac.writes),
        "plant": (runner.state.tolist(), runner.inputs.tolist(), runner.cycles, runner.syncs),
        "registers": sim.cpu.registers(), "sleeping": sim.cpu.sleeping,
        "exceptions": (sorted(sim.cpu.scs.state.pending), list(sim.cpu.scs.state.active)),
        "events": sim.cpu.scheduler.next_cycle(),
        "trace": {name: (sim.trace.get(name).ticks().tolist(),
                         sim.trace.get(name).values().tolist())
                  for name in sim.trace.names()},
    }


def _wakes(sim: Simulation) -> int:
    return sim.cpu.wake.wakes() if sim.cpu.wake is not None else 0


def test_control_loop_is_the_same_with_the_native_wake(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    runs = []
    for wake in ("1", "0"):
        sim = _simulation(monkeypatch, wake, control_loop)
        result = sim.run(until_s=0.05)
        assert result.stop is StopKind.CYCLE_LIMIT
        runs.append((result, _observed(sim), _wakes(sim)))
    (native, seen_native, wakes), (python, seen_python, _) = runs
    assert wakes >= 495  # every step of 5 ms but the first few
    assert native == python
    assert seen_native == seen_python


def test_traced_irq_entries_and_periodic_samples_are_the_same(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    # The irq.* observer hears of the wake's entries when Python replays its log, and the
    # periodic samples (every 0.37 ms, off the 0.1 ms grid) are Python events among the
    # timer's: the wake hands each back in its turn.
    runs = []
    for wake in ("1", "0"):
        sim = _simulation(monkeypatch, wake, control_loop,
                          trace=["irq.*", "reg.TIM0.SR", "reg.DAC0.DR", "fw.steps_done"],
                          trace_period_s=0.37e-3)
        sim.run(until_s=0.03)
        runs.append((_observed(sim), _wakes(sim)))
    (seen_native, wakes), (seen_python, _) = runs
    assert wakes > 200
    entries = seen_native["trace"]["irq.IRQ0"]
    assert len(entries[0]) > 500  # an entry and an exit per step
    assert seen_native == seen_python


@pytest.mark.parametrize("stops_s", [
    (0.0101, 0.0102, 0.0150),
    # At an overflow's cycle exactly, one cycle before and after, and mid-sleep.
    (5141 / 50e6, 10141 / 50e6, 15140 / 50e6, 15142 / 50e6, 0.0005, 0.0205),
])
def test_runs_in_pieces_stop_where_the_python_loop_stops(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path,
        stops_s: tuple[float, ...]) -> None:
    runs = []
    for wake in ("1", "0"):
        sim = _simulation(monkeypatch, wake, control_loop)
        pieces = []
        for stop_s in stops_s:
            result = sim.run(until_cycles=round(stop_s * 50e6))
            pieces.append((result, _observed(sim)))
        runs.append(pieces)
    assert runs[0] == runs[1]


def test_the_firmware_runs_to_its_exit_the_same(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path, tmp_path: Path) -> None:
    # The wake hands the run back when the firmware stops the timer (a Python write) and
    # prints through semihosting; a reset then starts it all again, natively again.
    elf = patched_copy(control_loop, "control_steps", 300, tmp_path)
    runs = []
    for wake in ("1", "0"):
        printed: list[str] = []
        sim = _simulation(monkeypatch, wake, elf, console=printed.append)
        first = sim.run()
        seen_first = _observed(sim)
        sim.reset()
        second = sim.run()
        runs.append((first, seen_first, second, _observed(sim), "".join(printed),
                     _wakes(sim)))
    native, python = runs
    assert native[0].stop is StopKind.EXIT and native[0].exit_code == 0
    assert "steps=300" in native[4]
    assert native[5] >= 2 * 299
    assert native[:5] == python[:5]


def test_a_debugger_keeps_the_wake_in_python_and_profiles_are_the_same(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    from cosim.iss.profiling import Profiler

    runs = []
    for wake in ("1", "0"):
        sim = _simulation(monkeypatch, wake, control_loop)
        sim.run(until_s=0.002)
        served = [_wakes(sim)]
        sim.cpu.debug_hooks()  # a debugger attached: its hooks and stops are Python's
        sim.run(until_s=0.004)
        served.append(_wakes(sim))
        sim.cpu.debug = None
        profiler = Profiler(sim.cpu)
        profiler.enable()  # block counting: the wake goes on, the counts are the same
        sim.run(until_s=0.012)
        served.append(_wakes(sim))
        profile = (profiler.flat_profile(), profiler.annotate("IRQ0_Handler"),
                   profiler.annotate("main"))
        profiler.disable()
        sim.run(until_s=0.014)
        runs.append((_observed(sim), profile, served))
    (seen_native, profile_native, served), python = runs
    assert served[0] > 10 and served[0] == served[1] and served[2] > served[1] + 70
    assert sum(row.instructions for row in profile_native[0]) > 0
    assert (seen_native, profile_native) == python[:2]


def _events_at_overflows(sim: Simulation, period: int, first: int) -> list[tuple[Any, ...]]:
    """Events of the test's own at the overflows' cycles: one scheduled long before (it
    comes first among that cycle's events), one scheduled after the overflow before it
    fired (it comes after), and one scheduled then at priority -1, as the plant's
    lookahead events are (it comes first all the same). Each records what it sees of
    the timer and the NVIC."""
    timer, scheduler, state = sim.devices["TIM0"], sim.cpu.scheduler, sim.cpu.scs.state
    assert isinstance(timer, BasicTimer)
    seen: list[tuple[Any, ...]] = []

    def look(cycle: int, label: str) -> None:
        seen.append((label, cycle, sim.cpu.cycles, len(timer.updates),
                     timer.peek(timer.base + 0x10, cycle), sorted(state.pending),
                     list(state.active), sim.cpu.sleeping))

    def later(cycle: int) -> None:
        scheduler.schedule(cycle + period // 2, lambda at: look(at, "after"))
        scheduler.schedule(cycle + period // 2, lambda at: look(at, "urgent"), priority=-1)

    for k in range(20, 400, 37):
        scheduler.schedule(first + k * period, lambda at: look(at, "before"))
        scheduler.schedule(first + k * period - period // 2, later)
    return seen


def test_python_events_at_an_overflow_keep_their_order(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    period, first = 5000, 5141
    runs = []
    for wake in ("1", "0"):
        sim = _simulation(monkeypatch, wake, control_loop)
        seen = _events_at_overflows(sim, period, first)
        sim.cpu.halt_at(first + 250 * period)
        halted = sim.run(until_s=0.05)
        seen.append(("end", _observed(sim)))
        runs.append((halted, seen, _wakes(sim)))
    (halted, seen_native, wakes), python = runs
    assert halted.stop is StopKind.HALTED and halted.cycles == first + 250 * period
    assert wakes > 200 and len(seen_native) == 3 * 7 + 1
    assert (halted, seen_native) == python[:2]


def test_masked_or_disabled_interrupts_are_left_to_python(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    # PRIMASK set behind the firmware's back (the wake pends the line, cannot take it and
    # hands it over), then the IRQ disabled in the NVIC (the wake pends it for Python,
    # whose core stays asleep), then both undone: the same runs both ways.
    from unicorn.arm_const import UC_ARM_REG_PRIMASK

    runs = []
    for wake in ("1", "0"):
        sim = _simulation(monkeypatch, wake, control_loop)
        state, pieces = sim.cpu.scs.state, []
        for until_ms, change in ((1, None), (2, "mask"), (3, "unmask"), (4, "disable"),
                                 (5, "enable"), (12, None)):
            if change in ("mask", "unmask"):
                sim.cpu.uc.reg_write(UC_ARM_REG_PRIMASK, int(change == "mask"))
            elif change == "disable":
                state.enabled_irqs.discard(0)
            elif change == "enable":
                state.enabled_irqs.add(0)
            result = sim.run(until_s=until_ms * 1e-3)
            pieces.append((change, result, _observed(sim)))
        runs.append((pieces, _wakes(sim)))
    assert runs[0][1] > 60  # (after a wake that served nothing, 32 sleeps in Python)
    assert runs[0][0] == runs[1][0]


def test_every_fast_path_off_turns_the_wake_off(
        monkeypatch: pytest.MonkeyPatch, control_loop: Path) -> None:
    monkeypatch.setenv("COSIM_FASTIO", "0")
    monkeypatch.setenv(WAKE_ENV_VAR, "1")
    sim = Simulation("generic-m3", control_loop, RlcLowPass(), wiring=LOOP_WIRING,
                     console=lambda _text: None)
    assert sim.cpu.wake is None and sim.cpu.fast_return is None
    monkeypatch.setenv("COSIM_FASTIO", "plant")  # timers' SR clears in Python: nothing served
    sim = Simulation("generic-m3", control_loop, RlcLowPass(), wiring=LOOP_WIRING,
                     console=lambda _text: None)
    assert sim.run(until_s=0.002).cycles == 100_000
    assert sim.cpu.wake is not None and sim.cpu.wake.wakes() == 0
