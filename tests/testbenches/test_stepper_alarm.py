"""The stepper testbench with TIM1's CCR1 writes (every delay()'s alarm) served in C
(``COSIM_NATIVE_ALARM`` 1, the default) and in Python (``0``, the reference): the same
cycles, instructions, events, console, metrics, traces, timer and UART state."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.sync.native_stepper import fastgpio_library
from cosim.testbench import load_testbench, run_variant
from cosim.testbench.record import RunRecord
from tests.testbenches.test_stepper_native import _timer_state, assert_same_run

pytestmark = pytest.mark.skipif(fastgpio_library() is None,
                                reason="the _fastgpio library is not built")
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def stepper_elf(firmware: Callable[[str, str], Path]) -> Path:
    return firmware("cosim-uno", "sketches/stepper/stepper")


def _run(monkeypatch: pytest.MonkeyPatch, alarm: str, duration: str = "7 s",
         testbench: str = "stepper.toml") -> RunRecord:
    monkeypatch.setenv("COSIM_NATIVE_ALARM", alarm)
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
    python = _run(monkeypatch, "0")
    native = _run(monkeypatch, "1")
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
