"""A debugger's interrupt arrives on another thread at any moment, also while a
peripheral callback runs: the run it interrupts must resume exactly as if nothing had
happened, every peripheral access applied once (a stop inside a callback would replay
the access, its side effects twice)."""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from cosim.analog.models.rlc_lowpass import RlcLowPass
from cosim.iss.cpu import StopKind
from cosim.sync.simulation import Simulation

END_CYCLES = 2_500_000  # 50 ms of the 10 kHz loop: 500 interrupts, 2000 accesses
STOPS = 3  # the run goes on, 50 ms at a time, until the thread got in this often


def _loop(firmware: Callable[[str, str], Path]) -> Simulation:
    return Simulation("generic-m3", firmware("generic-m3", "examples/control_loop"),
                      RlcLowPass(), wiring={"DAC0.out": "v_in", "ADC0.ch0": "v_out"},
                      console=lambda _text: None)


def test_interrupts_from_a_thread_apply_every_access_once(
        firmware: Callable[[str, str], Path]) -> None:
    sim = _loop(firmware)
    done = threading.Event()

    def interrupt_repeatedly() -> None:
        while not done.is_set():
            sim.cpu.request_stop()
            time.sleep(0.0002)

    thread = threading.Thread(target=interrupt_repeatedly)
    # The thread needs the GIL to ask, which the run gives up at its ctypes calls and at
    # the switch interval: the fewer calls a step makes, the rarer the first. A short
    # interval lets the thread in often however few there are.
    interval_s = sys.getswitchinterval()
    sys.setswitchinterval(5e-5)
    thread.start()
    stops, end_cycles = 0, 0
    try:
        # With the native wake a 50 ms run takes a few ms of wall time, which a thread
        # asking every 0.2 ms may not get into three times: the run goes on until it has
        # (at most 40 times as long).
        while stops < STOPS and end_cycles < 40 * END_CYCLES:
            end_cycles += END_CYCLES
            while sim.run(until_cycles=end_cycles).stop is StopKind.INTERRUPTED:
                stops += 1
    finally:
        done.set()
        thread.join()
        sys.setswitchinterval(interval_s)
    sim.cpu.clear_stop_request()
    assert stops >= STOPS
    reference = _loop(firmware)
    reference.run(until_cycles=end_cycles)
    assert sim.cpu.cycles == reference.cpu.cycles
    assert sim.cpu.instructions == reference.cpu.instructions
    dac, dac_reference = sim.cpu.bus.device("DAC0"), reference.cpu.bus.device("DAC0")
    assert dac.writes == dac_reference.writes  # type: ignore[attr-defined]
    adc, adc_reference = sim.cpu.bus.device("ADC0"), reference.cpu.bus.device("ADC0")
    samples, expected = adc.samples, adc_reference.samples  # type: ignore[attr-defined]
    assert [(s.cycle, s.code) for s in samples] == [(s.cycle, s.code) for s in expected]
    # Each stop synchronises the plant, which splits one exact ZOH interval in two: the
    # plant agrees to rounding, not bit for bit.
    assert np.allclose([s.input_V for s in samples], [s.input_V for s in expected],
                       rtol=1e-12, atol=1e-15)
