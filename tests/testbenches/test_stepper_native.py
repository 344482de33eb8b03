"""The stepper testbench with the native stepper runner and GPIO write path
(``COSIM_FASTGPIO`` 1, the default), the native runner with every access in Python
(``plant``), and PlantRunner with the adaptive solver (``0``, the reference): the same
cycles, instructions, located events, console, metrics and traces, bit for bit. And the
trace samples of firmware variables, skipped while the core sleeps, against one event
per sample."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cosim.sync.fastgpio import fast_gpio_for
from cosim.sync.native_stepper import NativeStepperRunner, fastgpio_library
from cosim.sync.plant_runner import PlantRunner
from cosim.sync.sampling import PeriodicSampler
from cosim.testbench import load_testbench, run_variant
from cosim.testbench.record import RunRecord

pytestmark = pytest.mark.skipif(fastgpio_library() is None,
                                reason="the _fastgpio library is not built")
ROOT = Path(__file__).resolve().parents[2]


def _run(monkeypatch: pytest.MonkeyPatch, mode: str, duration: str = "7 s") -> RunRecord:
    monkeypatch.setenv("COSIM_FASTGPIO", mode)
    bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                           [("testbench.duration", duration)])
    return run_variant(bench)


def assert_same_run(a: RunRecord, b: RunRecord) -> None:
    """Every observable of two runs is equal, bit for bit (the wall time aside)."""
    sa, sb = a.simulation, b.simulation
    assert (sa.cycles, sa.cpu.instructions) == (sb.cycles, sb.cpu.instructions)
    assert sa.runner is not None and sb.runner is not None
    assert sa.runner.events == sb.runner.events
    assert sa.runner.syncs == sb.runner.syncs
    assert sa.runner.state.tobytes() == sb.runner.state.tobytes()
    assert a.console == b.console and a.uart_output == b.uart_output
    assert {k: v for k, v in a.metrics.items() if k != "real_time_factor"} == \
        {k: v for k, v in b.metrics.items() if k != "real_time_factor"}
    assert sa.trace.names() == sb.trace.names()
    for name in sa.trace.names():
        ca, cb = sa.trace.get(name), sb.trace.get(name)
        assert np.array_equal(ca.ticks(), cb.ticks()), name
        assert ca.values().tobytes() == cb.values().tobytes(), name


@pytest.fixture(scope="module")
def stepper_elf(firmware: Callable[[str, str], Path]) -> Path:
    return firmware("cosim-uno", "sketches/stepper/stepper")


def test_the_stepper_run_is_the_same_with_every_path(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    native, plant_only, python = (_run(monkeypatch, mode) for mode in ("1", "plant", "0"))
    assert isinstance(native.simulation.runner, NativeStepperRunner)
    assert isinstance(plant_only.simulation.runner, NativeStepperRunner)
    assert type(python.simulation.runner) is PlantRunner
    assert native.simulation.fastgpio is not None and plant_only.simulation.fastgpio is None
    served, passed = native.simulation.fastgpio.counts()
    assert served >= 2200 and passed < 20   # every step's BSRR write but the first
    assert len(python.simulation.runner.events) > 1000   # halts and releases all the way
    assert_same_run(native, python)
    assert_same_run(plant_only, python)
    assert 300 <= native.metrics["pull_out_rate_sps"] <= 2000


def test_skipped_and_quiet_samples_are_the_samples_of_every_tick(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    # (The Python sampler's skipping: the native wake's samples draw at every tick.)
    monkeypatch.setenv("COSIM_WAKE_SAMPLES", "0")
    skipped = _run(monkeypatch, "1", "2 s")
    monkeypatch.setattr(PeriodicSampler, "skip_while_asleep", False)
    monkeypatch.setattr(PeriodicSampler, "quiet_events", False)
    every_tick = _run(monkeypatch, "1", "2 s")
    assert_same_run(skipped, every_tick)
    # Fewer events were scheduled: the ticks of a sleep were recorded by one.
    assert skipped.simulation.cpu.scheduler.sequence_counter.value < \
        every_tick.simulation.cpu.scheduler.sequence_counter.value - 500


def test_an_observer_that_must_see_each_change_keeps_writes_in_python(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    monkeypatch.setenv("COSIM_FASTGPIO", "1")
    bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                           [("testbench.duration", "1 s")])
    seen: list[tuple[int, int, bool, int]] = []

    def watch(sim: object) -> None:
        port = sim.devices["GPIOA"]  # type: ignore[attr-defined]
        clock = sim.cpu.clock.state  # type: ignore[attr-defined]
        # An observer that reads the time itself must be called at each change.
        port.observers.append(lambda cycle, pin, level: seen.append(
            (cycle, pin, level, clock.cycles)))

    watched = run_variant(bench, instrument=watch)
    assert watched.simulation.fastgpio.counts()[0] == 0
    assert seen and all(cycle <= now for cycle, _pin, _level, now in seen)
    assert_same_run(watched, _run(monkeypatch, "0", "1 s"))


def test_a_wired_plant_event_hands_the_runner_to_python(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    def connect_halfway(sim: object) -> None:
        runner = sim.runner  # type: ignore[attr-defined]
        scheduler = sim.cpu.scheduler  # type: ignore[attr-defined]
        halts: list[int] = []
        scheduler.schedule(8_000_000, lambda cycle: runner.connect_event(
            "halt", lambda at, _level: halts.append(at)))

    results = []
    for mode in ("1", "0"):
        monkeypatch.setenv("COSIM_FASTGPIO", mode)
        bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                               [("testbench.duration", "1 s")])
        results.append(run_variant(bench, instrument=connect_halfway))
    native, python = results
    assert isinstance(native.simulation.runner, NativeStepperRunner)
    assert not native.simulation.runner.is_native
    served, passed = native.simulation.fastgpio.counts()
    assert served > 0 and passed > 10   # native until the event was wired
    assert_same_run(native, python)


def test_a_reset_runs_the_same_again(monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    again = []
    for mode in ("1", "0"):
        first = _run(monkeypatch, mode, "0.5 s")
        sim = first.simulation
        plant_samples = {name: sim.trace.get(name).values() for name in sim.trace.names()
                         if name.startswith("plant.")}
        events, end_cycles = list(sim.runner.events), sim.cycles
        sim.reset()
        sim.run(until_cycles=end_cycles)
        assert sim.runner.events == events
        for name, values in plant_samples.items():   # (RAM is not reset: fw.* may differ)
            assert np.array_equal(sim.trace.get(name).values(), values), name
        again.append(first)
    assert_same_run(*again)


def test_python_sees_the_port_as_the_native_path_left_it(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    native, python = _run(monkeypatch, "1", "0.3 s"), _run(monkeypatch, "0", "0.3 s")
    a, b = native.simulation.devices["GPIOA"], python.simulation.devices["GPIOA"]
    base = a.base
    assert a.peek(base + 0x08, 0) == b.peek(base + 0x08, 0) != 0   # ODR
    assert a.bank.value_of("BSRR") == b.bank.value_of("BSRR") != 0
    assert a.read(base + 0x04, 4, native.simulation.cycles) == \
        b.read(base + 0x04, 4, python.simulation.cycles)          # IDR reads outputs back
    assert [a.output_level(pin) for pin in (4, 7, 8, 12)] == \
        [b.output_level(pin) for pin in (4, 7, 8, 12)]


def test_no_native_gpio_without_the_native_stepper(stepper_elf: Path) -> None:
    from cosim.iss.board import load_board
    from cosim.iss.cpu import Cpu
    from cosim.iss.elf import ElfImage

    cpu = Cpu(load_board("cosim-uno"), ElfImage.load(stepper_elf))
    assert fast_gpio_for(cpu, None) is None


def test_a_replaced_sink_keeps_writes_in_python(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    changes: list[tuple[int, bool]] = []

    class Recording:
        def __init__(self, sink: object) -> None:
            self.sink = sink

        def drive_level(self, cycle: int, level: bool) -> None:
            changes.append((cycle, level))
            self.sink.drive_level(cycle, level)  # type: ignore[attr-defined]

    def replace(sim: object) -> None:
        port = sim.devices["GPIOA"]  # type: ignore[attr-defined]
        port.sinks[4] = Recording(port.sinks[4])

    results = []
    for mode in ("1", "0"):
        monkeypatch.setenv("COSIM_FASTGPIO", mode)
        bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                               [("testbench.duration", "0.5 s")])
        results.append(run_variant(bench, instrument=replace))
    assert results[0].simulation.fastgpio.counts()[0] == 0
    half = len(changes) // 2   # both runs saw every IN1 change, at the same cycles
    assert half > 20 and changes[:half] == changes[half:]
    assert_same_run(*results)


def test_the_native_locator_times_every_access_as_the_python_one(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    from cosim.sync.fastgpio import FastGpio

    native = _run(monkeypatch, "1", "3 s")
    assert native.simulation.cpu.mmio.native_locate is not None
    monkeypatch.setattr(FastGpio, "native_locator", False)
    python = _run(monkeypatch, "1", "3 s")
    assert python.simulation.cpu.mmio.native_locate is None
    assert_same_run(native, python)
    uart = (native.simulation.devices["UART0"], python.simulation.devices["UART0"])
    assert uart[0].tx_writes == uart[1].tx_writes and len(uart[0].tx_writes) > 50
    timers = (native.simulation.devices["TIM1"], python.simulation.devices["TIM1"])
    assert timers[0].bank.values == timers[1].bank.values


def _timer_state(sim: object) -> list[tuple[object, ...]]:
    """Every basic timer's registers as Python sees them, its matches and updates."""
    from cosim.iss.peripherals.timer import BasicTimer

    cycles = sim.cycles  # type: ignore[attr-defined]
    return [(name, device.dump(cycles), device.matches, device.updates)
            for name, device in sim.devices.items()  # type: ignore[attr-defined]
            if isinstance(device, BasicTimer)]


def test_native_timer_and_uart_registers_give_what_python_gives(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    monkeypatch.setenv("COSIM_FASTREGS", "0")
    python = _run(monkeypatch, "1", "3 s")
    assert python.simulation.fastgpio.registers is None
    monkeypatch.setenv("COSIM_FASTREGS", "1")
    native = _run(monkeypatch, "1", "3 s")
    served = native.simulation.fastgpio.registers
    assert served is not None and {t.name for t in served.timers} == {"TIM0", "TIM1"}
    assert [uart.name for uart in served.uarts] == ["UART0"]
    native_accesses, _passed = served.counts()
    # TIM1's CNT reads and SR clears, UART0's SR and CR reads and DR writes into the
    # holding register (CCR1 and CR writes are Python's)
    assert native_accesses > 600
    assert_same_run(native, python)
    assert _timer_state(native.simulation) == _timer_state(python.simulation)
    assert python.simulation.devices["TIM1"].matches   # the alarms did ring
    uarts = (native.simulation.devices["UART0"], python.simulation.devices["UART0"])
    assert uarts[0].transmitted == uarts[1].transmitted and len(uarts[0].transmitted) > 50
    # The DR writes C put in the holding register, logged at the cycles Python gives.
    assert uarts[0].tx_writes == uarts[1].tx_writes and uarts[0].mirror.log_len == 0
    assert uarts[0]._holding == uarts[1]._holding
    assert uarts[0].sr == uarts[1].sr == uarts[0].mirror.sr
    assert uarts[0].bank.values == uarts[1].bank.values
    assert uarts[0].mirror.cr == uarts[0].bank.values[0x08]
    # The reference of every path too.
    assert_same_run(native, _run(monkeypatch, "0", "3 s"))
