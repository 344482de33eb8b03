"""The native exception return (cosim/iss/_fastreturn.c) against the Python hook: the
same firmware gives the same cycles, instructions, registers, output and exception state
with every return in Python (``COSIM_FASTIO=0``) and with the common ones in C."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from cosim.iss.board import load_board
from cosim.iss.cpu import Cpu
from cosim.iss.elf import ElfImage
from cosim.iss.fast_return import FASTIO_ENV_VAR, fast_return_library

Firmware = Callable[[str, str], Path]

pytestmark = pytest.mark.skipif(fast_return_library() is None,
                                reason="_fastreturn is not built")

PROGRAMS = [("generic-m3", "tests/exceptions"), ("generic-m3", "tests/systick"),
            ("generic-m3", "tests/wfi"), ("generic-m4f", "tests/exc_frames"),
            ("generic-m4f", "tests/exceptions"), ("generic-m0", "tests/systick"),
            ("generic-m0", "tests/wfi"), ("generic-m3", "tests/fault_exc_return"),
            ("generic-m0", "tests/fault_exc_return")]


def _run(monkeypatch: pytest.MonkeyPatch, firmware: Firmware, board: str, program: str,
         mode: str) -> tuple[Cpu, tuple[object, ...]]:
    monkeypatch.setenv(FASTIO_ENV_VAR, mode)
    chunks: list[str] = []
    cpu = Cpu(load_board(board), ElfImage.load(firmware(board, program)),
              console=chunks.append)
    try:
        result: object = cpu.run(until_cycles=50_000_000)
    except Exception as error:  # a fault the firmware does not handle: compare it too
        result = str(error)
    state = cpu.scs.state
    return cpu, (result, cpu.cycles, cpu.instructions, cpu.registers(), "".join(chunks),
                 sorted(state.pending), list(state.active), cpu.clock.exception_cycles)


@pytest.mark.parametrize(("board", "program"), PROGRAMS)
def test_native_returns_change_nothing(monkeypatch: pytest.MonkeyPatch, firmware: Firmware,
                                       board: str, program: str) -> None:
    native_cpu, native = _run(monkeypatch, firmware, board, program, "1")
    python_cpu, python = _run(monkeypatch, firmware, board, program, "0")
    assert python_cpu.fast_return is None and native_cpu.fast_return is not None
    assert native == python


def test_a_periodic_interrupt_returns_natively(monkeypatch: pytest.MonkeyPatch,
                                              firmware: Firmware) -> None:
    cpu, _observed = _run(monkeypatch, firmware, "generic-m3", "tests/systick", "1")
    assert cpu.fast_return is not None and cpu.fast_return.served() > 0


def test_exception_observers_see_each_return_at_its_cycle(
        monkeypatch: pytest.MonkeyPatch, firmware: Firmware) -> None:
    # The irq.* trace reads the cycle count when told of a return, which the native hook
    # makes before Python hears of it.
    from cosim.analog.models.rc_lowpass import RcLowPass
    from cosim.sync.simulation import Simulation

    traces = []
    for mode in ("1", "0"):
        monkeypatch.setenv(FASTIO_ENV_VAR, mode)
        sim = Simulation("generic-m3", firmware("generic-m3", "tests/lockstep"),
                         RcLowPass(resistance_ohm=1e3, capacitance_F=1e-6),
                         wiring={"DAC0.out": "v_in", "ADC0.ch0": "v_out"},
                         console=lambda _text: None, trace=["irq.*"])
        sim.run(until_s=0.02)
        if mode == "1":
            assert sim.cpu.fast_return is not None and sim.cpu.fast_return.served() > 0
        traces.append({name: (sim.trace.get(name).ticks().tolist(),
                              sim.trace.get(name).values().tolist())
                       for name in sim.trace.names()})
    assert traces[0] == traces[1] and traces[0]
