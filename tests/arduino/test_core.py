"""The Arduino core on cosim-uno: time against exact cycles, Serial, interrupts, Blink."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.analog.models.motion_platform import MotionPlatform
from cosim.sync.simulation import Simulation
from cosim.sync.uart_links import CaptureTx, ConsoleTx, ScriptedRx

CLOCK_HZ = 16_000_000
CYCLES_PER_MS = CLOCK_HZ // 1000
DELAYS_MS = [1, 2, 7, 33, 100, 250, 1000, 70]


def _words(sim: Simulation, symbol: str, count: int = 1) -> list[int]:
    return list(sim.cpu.read_words(symbol, count))


def _timing_run(sketch: Callable[[str], Path], plant: object = None,
                **kwargs: Any) -> Simulation:
    sim = Simulation("cosim-uno", sketch("tests/timing"), plant, **kwargs)
    assert sim.run_until(lambda s: _words(s, "done")[0] == 1, every_s=0.1, limit_s=3.0)
    return sim


def test_delay_lasts_its_milliseconds_in_exact_cycles(sketch: Callable[[str], Path]) -> None:
    sim = _timing_run(sketch)
    measured = _words(sim, "delay_cycles", len(DELAYS_MS))
    excess = [m - ms * CYCLES_PER_MS for m, ms in zip(measured, DELAYS_MS, strict=True)]
    # Every delay wakes on one compare alarm at its deadline cycle: the same few cycles
    # late each time, whatever its length.
    assert len(set(excess)) == 1, excess
    assert 0 < excess[0] < 200, excess
    # With interrupts masked by the caller: as long, and they come back masked.
    masked = _words(sim, "masked_delay_cycles")[0] - 3 * CYCLES_PER_MS
    assert 0 < masked < 200 and _words(sim, "masked_after_delay")[0] == 1


def test_the_alarm_restarts_a_sleep_it_interrupts_inside_its_window(
        sketch: Callable[[str], Path]) -> None:
    # Between the flag load and the WFI (ldr, cbnz, wfi: 6 bytes) the handler sends the
    # return address back to the load; after the WFI it leaves it alone.
    sim = _timing_run(sketch)
    start, end = _words(sim, "window_start")[0], _words(sim, "window_end")[0]
    assert end - start == 6
    assert _words(sim, "window_pc_inside")[0] == start
    assert _words(sim, "window_pc_after")[0] == end


def test_millis_and_micros_follow_simulated_time(sketch: Callable[[str], Path]) -> None:
    sim = _timing_run(sketch)
    ms = np.array(_words(sim, "sample_ms", 8), dtype=np.int64)
    us = np.array(_words(sim, "sample_us", 8), dtype=np.int64)
    cycles = np.array(_words(sim, "sample_cycles", 8), dtype=np.int64)
    # micros() against the cycle counter: one microsecond per 16 cycles, no drift. The
    # offset varies only by micros()' truncation to whole microseconds (< 1 us) and the
    # few cycles between its counter read and the DWT read after it.
    offset = us - (cycles - cycles[0]) / 16.0
    assert np.ptp(offset) < 1.5
    assert np.all((us // 1000 - ms) >= 0) and np.all((us // 1000 - ms) <= 1)
    # The tick interrupt: TIM0 wraps exactly every 65536 us, at 16 cycles per us.
    wraps = np.diff(sim.devices["TIM0"].updates)  # type: ignore[attr-defined]
    assert len(wraps) > 10 and set(wraps.tolist()) == {65536 * 16}
    # millis() at its sample instant equals the simulated milliseconds since TIM0 began.
    start = sim.devices["TIM0"].updates[0] - 65536 * 16  # type: ignore[attr-defined]
    assert ms[-1] * CYCLES_PER_MS <= sim.cycles - start


def test_delay_microseconds(sketch: Callable[[str], Path]) -> None:
    sim = _timing_run(sketch)
    short, long = _words(sim, "short_us_cycles")[0], _words(sim, "long_us_cycles")[0]
    assert 10 * 16 <= short < 10 * 16 + 40
    assert 500 * 16 <= long < 500 * 16 + 400


def test_serial_prints_on_the_console(sketch: Callable[[str], Path]) -> None:
    lines: list[str] = []
    sim = _timing_run(sketch, uart={"UART0": [ConsoleTx(lines.append)]})
    sim.run(until_s=sim.time_s + 0.01)   # let the ring drain at 115200 baud
    text = "".join(lines)
    assert "timing done\r\n" in text
    assert "int=-42\r\n" in text and "hex=FF\r\n" in text and "float=3.1416\r\n" in text
    assert "ms=" in text


def test_serial_reads_and_echoes(sketch: Callable[[str], Path]) -> None:
    capture = CaptureTx()
    sim = _timing_run(sketch, uart={"UART0": [capture, ScriptedRx([(2.5, b"ping\n")])]})
    sim.run(until_s=2.6)
    assert capture.data.endswith(b"ping\n")


def test_attach_interrupt_counts_rising_edges_on_d2(sketch: Callable[[str], Path]) -> None:
    sim = _timing_run(sketch)
    gpio = sim.devices["GPIOA"]
    for _ in range(5):
        sim.run(until_s=sim.time_s + 0.001)
        gpio.set_input(2, True, sim.cycles)  # type: ignore[attr-defined]
        sim.run(until_s=sim.time_s + 0.001)
        gpio.set_input(2, False, sim.cycles)  # type: ignore[attr-defined]
    sim.run(until_s=sim.time_s + 0.001)
    assert _words(sim, "edges")[0] == 5


def test_blink_toggles_pin_13_at_its_delay(sketch: Callable[[str], Path]) -> None:
    sim = Simulation("cosim-uno", sketch("blink"), trace=["pin.GPIOA.13"])
    start = time.perf_counter()
    sim.run(until_s=10.0)
    wall_s = time.perf_counter() - start
    channel = sim.trace.get("pin.GPIOA.13")
    ticks, levels = channel.ticks(), channel.values()
    assert levels[1:].tolist() == [1, 0] * 5
    intervals = np.diff(ticks[1:])
    # Each half period is delay(1000) plus the same few cycles of digitalWrite and loop:
    # the two half periods are each constant to the cycle after the first.
    assert set(intervals[1::2].tolist()) == {intervals[1]}
    assert set(intervals[2::2].tolist()) == {intervals[2]}
    assert all(CLOCK_HZ < i < CLOCK_HZ + 200 for i in intervals)
    # An idle sketch sleeps: far faster than real time (the acceptance asks for 50x).
    assert sim.time_s / wall_s > 50


def test_analog_read_and_write(sketch: Callable[[str], Path]) -> None:
    # A0 reads a plant output of 0.17453 "V" (the platform's rocker angle at rest):
    # 12-bit code round(0.17453 / 5 * 4095) = 143, 10 bits 35.
    sim = _timing_run(sketch, plant=MotionPlatform(), wiring={"ADC0.ch0": "rocker_left_rad"})
    assert _words(sim, "adc_a0")[0] == _words(sim, "adc_0")[0] == 143 >> 2
    assert 1664 <= _words(sim, "adc_cycles")[0] < 1664 + 200   # 104 us conversion
    pwm0, pwm1 = sim.devices["PWM0"], sim.devices["PWM1"]
    assert pwm1.duty(4) == pytest.approx(128 / 255)    # type: ignore[attr-defined]
    assert pwm0.duty(1) == pytest.approx(65 / 256)     # type: ignore[attr-defined]
    assert pwm0.duty(2) == 1.0                         # type: ignore[attr-defined]
    assert pwm1.period_cycles == 2 * 64 * 255          # type: ignore[attr-defined]
    assert pwm0.period_cycles == 64 * 256              # type: ignore[attr-defined]
