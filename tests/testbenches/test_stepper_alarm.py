"""The stepper testbench with TIM1's CCR1 writes (every delay()'s alarm) served in C
(``COSIM_NATIVE_ALARM`` 1, the default) and in Python (``0``, the reference): the same
cycles, instructions, events, console, metrics, traces, timer and UART state."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.switches import switch_on
from cosim.sync.native_stepper import fastgpio_library
from cosim.testbench import load_testbench, run_variant
from cosim.testbench.record import RunRecord
from tests.testbenches.test_stepper_native import _timer_state, assert_same_run

pytestmark = pytest.mark.skipif(
    fastgpio_library() is None or not switch_on("COSIM_FASTIO"),
    reason="_fastgpio is not built, or COSIM_FASTIO=0 turns the native paths off")
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def stepper_elf(firmware: Callable[[str, str], Path]) -> Path:
    return firmware("cosim-uno", "sketches/stepper/stepper")


def _run(monkeypatch: pytest.MonkeyPatch, alarm: str, duration: str = "7 s",
         testbench: str = "stepper.toml", wake_alarm: str = "1",
         wake_samples: str = "1", wake_uart: str | None = None) -> RunRecord:
    monkeypatch.setenv("COSIM_NATIVE_ALARM", alarm)
    monkeypatch.setenv("COSIM_WAKE_UART", wake_uart if wake_uart is not None else alarm)
    monkeypatch.setenv("COSIM_WAKE_ALARM", wake_alarm)
    monkeypatch.setenv("COSIM_WAKE_SAMPLES", wake_samples)
    bench = load_testbench(ROOT / "testbenches" / testbench,
                           [("testbench.duration", duration)])
    return run_variant(bench)


def assert_same_devices(a: RunRecord, b: RunRecord) -> None:
    """The timers' registers, matches and updates, and the UART's state, are equal."""
    assert _timer_state(a.simulation) == _timer_state(b.simulation)
    uarts = (a.simulation.devices["UART0"], b.simulation.devices["UART0"])
    assert uarts[0].transmitted == uarts[1].transmitted
    assert uarts[0].tx_writes == uarts[1].tx_writes
    assert uarts[0].bank.values == uarts[1].bank.values


def test_the_alarm_served_in_c_gives_the_python_run(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    python = _run(monkeypatch, "0", wake_alarm="0", wake_samples="0")
    native = _run(monkeypatch, "1", wake_alarm="0", wake_samples="0")
    timer = native.simulation.devices["TIM1"]
    assert timer.alarm is not None and python.simulation.devices["TIM1"].alarm is None
    assert len(timer.matches) > 2000   # every step's alarm rang
    served, _passed = native.simulation.fastgpio.registers.counts()
    served_python, _ = python.simulation.fastgpio.registers.counts()
    assert served - served_python > 2000   # the CCR1 writes
    assert_same_run(native, python)
    assert_same_devices(native, python)
    assert native.simulation.cpu.scheduler.sequence_counter.value == \
        python.simulation.cpu.scheduler.sequence_counter.value


@pytest.mark.parametrize(("wake_alarm", "wake_samples", "wake_uart"),
                         [("1", "0", "0"), ("0", "1", "0"), ("0", "0", "1"), ("1", "1", "0"),
                          ("1", "1", "1")])
def test_the_wake_firing_matches_samples_and_frames_gives_the_python_run(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path, wake_alarm: str,
        wake_samples: str, wake_uart: str) -> None:
    python = _run(monkeypatch, "0", wake_alarm="0", wake_samples="0")
    native = _run(monkeypatch, "1", wake_alarm=wake_alarm, wake_samples=wake_samples,
                  wake_uart=wake_uart)
    wake = native.simulation.cpu.wake
    assert wake is not None and python.simulation.cpu.wake is not None
    assert not python.simulation.cpu.wake.sources
    names = {source.name for source in wake.sources}
    assert ("TIM1 compare match" in names) == (wake_alarm == "1")
    assert ("trace samples" in names) == (wake_samples == "1")
    assert ("UART0 frame end" in names) == (wake_uart == "1")
    if wake_alarm == wake_samples == wake_uart == "1":
        assert wake.wakes() > 3000   # nearly every interrupt of the run
    assert wake.wakes() > (1000 if wake_samples == "1" else 200) if wake_alarm == "1" else True
    assert_same_run(native, python)
    assert_same_devices(native, python)
    assert native.simulation.cpu.scheduler.sequence_counter.value == \
        python.simulation.cpu.scheduler.sequence_counter.value


def test_a_python_write_between_native_ones_is_taken_in_order(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    """A CCR1 write from Python (here a test's event) after C's writes, and DIER and CNT
    writes that re-plan the match, see C's match adopted first."""
    def disturb(sim: object) -> None:
        timer = sim.devices["TIM1"]  # type: ignore[attr-defined]
        scheduler = sim.cpu.scheduler  # type: ignore[attr-defined]

        def rewrite(cycle: int) -> None:
            ccr1 = timer.peek(timer.base + 0x18, cycle)
            timer.write(timer.base + 0x18, 4, ccr1 + 1600, cycle)   # 100 us later
            timer.write(timer.base + 0x14, 4, timer.peek(timer.base + 0x14, cycle), cycle)

        for k in range(1, 9):
            scheduler.schedule(k * 1_000_003, rewrite)

    results = []
    for alarm in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE_ALARM", alarm)
        bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                               [("testbench.duration", "1 s")])
        results.append(run_variant(bench, instrument=disturb))
    assert_same_run(*results)
    assert_same_devices(*results)


def test_wake_samples_of_plain_events_are_the_quiet_ones(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    """The sampler's events lent to the wake, quiet or not (a plain event wakes the
    core), give what the Python sampler gives with one plain event per tick."""
    from cosim.sync.sampling import PeriodicSampler

    quiet = _run(monkeypatch, "1", "2 s")
    monkeypatch.setattr(PeriodicSampler, "quiet_events", False)
    plain = _run(monkeypatch, "1", "2 s")
    monkeypatch.setattr(PeriodicSampler, "skip_while_asleep", False)
    python = _run(monkeypatch, "0", "2 s", wake_alarm="0", wake_samples="0")
    assert_same_run(quiet, python)
    assert_same_run(plain, python)
    assert_same_devices(plain, python)


def test_a_sink_that_must_hear_each_frame_at_once_keeps_frames_in_python(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    heard: list[tuple[int, int, int]] = []

    class Immediate:
        """A sink that reads the clock: it must be called at the frame's cycle."""

        def __init__(self, clock: object) -> None:
            self._clock = clock

        def transmit(self, cycle: int, byte: int) -> None:
            heard.append((cycle, byte, self._clock.cycles))  # type: ignore[attr-defined]

    def attach(sim: object) -> None:
        uart = sim.devices["UART0"]  # type: ignore[attr-defined]
        uart.connect(Immediate(sim.cpu.clock.state))  # type: ignore[attr-defined]

    runs = []
    for switch in ("1", "0"):
        for name in ("COSIM_NATIVE_ALARM", "COSIM_WAKE_ALARM", "COSIM_WAKE_SAMPLES",
                     "COSIM_WAKE_UART"):
            monkeypatch.setenv(name, switch)
        bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                               [("testbench.duration", "2 s")])
        runs.append((run_variant(bench, instrument=attach), heard[:]))
        heard.clear()
    (native, native_heard), (python, python_heard) = runs
    # Called as the frames end, with the clock where Python's own run has it.
    assert len(native_heard) > 30 and native_heard == python_heard
    assert_same_run(native, python)


def test_the_motion_simulator_is_the_same_with_the_switches(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """The other Arduino testbench (no native GPIO path, so no native alarm, and no
    periodic samples) lends the wake nothing: the same run with the switches on and off."""
    firmware("cosim-uno", "sketches/motion_sim/motion_sim")
    native = _run(monkeypatch, "1", "3 s", "motion_sim.toml")
    wake = native.simulation.cpu.wake
    assert wake is not None and not wake.sources
    python = _run(monkeypatch, "0", "3 s", "motion_sim.toml", wake_alarm="0", wake_samples="0")
    assert_same_run(native, python)


def test_interrupt_traces_see_the_wakes_entries_at_their_cycles(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    """With ``irq.*`` traced (an exception observer), the wake's entries of the compare and
    UART interrupts are told at their cycles, as the Python loop tells them."""
    signals = ["fw.commanded_steps", "plant.rotor_steps", "pin.GPIOA.4", "irq.*"]
    runs = []
    for switch in ("1", "0"):
        for name in ("COSIM_NATIVE_ALARM", "COSIM_WAKE_ALARM", "COSIM_WAKE_SAMPLES",
                     "COSIM_WAKE_UART"):
            monkeypatch.setenv(name, switch)
        bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                               [("testbench.duration", "2 s"), ("trace.signals", signals)])
        runs.append(run_variant(bench))
    native, python = runs
    assert native.simulation.cpu.wake.wakes() > 200
    assert any(name.startswith("irq.") for name in native.simulation.trace.names())
    assert_same_run(native, python)
    assert_same_devices(native, python)


def test_a_run_in_slices_is_the_unbroken_run(
        monkeypatch: pytest.MonkeyPatch, stepper_elf: Path) -> None:
    """Fifty slices (each end an exact stop: the wake returns at its ``until`` with the
    lent events taken back) give the bits of one unbroken run with every path in Python."""
    from cosim.testbench.runner import run_in_slices

    seen: list[float] = []
    bench = load_testbench(ROOT / "testbenches" / "stepper.toml",
                           [("testbench.duration", "3 s")])
    monkeypatch.setenv("COSIM_NATIVE_ALARM", "1")
    sliced = run_variant(bench, driver=run_in_slices(lambda _v, done: seen.append(done), ""))
    assert len(seen) >= 50
    assert_same_run(sliced, _run(monkeypatch, "0", "3 s", wake_alarm="0", wake_samples="0"))
