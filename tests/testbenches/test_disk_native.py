"""The 20,000-track seek with the native ZOH step and event scan and with the numpy
reference (``COSIM_NATIVE_PLANT=0``): the same cycles, instructions, located events,
amplifier modes and metrics, and plant traces equal to 1e-12 of their range."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cosim.analog.solvers.zoh_native import native_advance
from cosim.testbench import load_testbench, run_variant
from cosim.testbench.record import RunRecord

pytestmark = pytest.mark.skipif(native_advance() is None,
                                reason="the _zohscan extension is not built")
ROOT = Path(__file__).resolve().parents[2]


def _seek(monkeypatch: pytest.MonkeyPatch, native: str) -> RunRecord:
    monkeypatch.setenv("COSIM_NATIVE_PLANT", native)
    bench = load_testbench(ROOT / "testbenches" / "disk_seek_long.toml", [])
    return run_variant(bench)


def test_the_long_seek_is_the_same_run_either_way(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    native, python = _seek(monkeypatch, "1"), _seek(monkeypatch, "0")
    a, b = native.simulation, python.simulation
    assert (a.cycles, a.cpu.instructions) == (b.cycles, b.cpu.instructions)
    assert [(e.cycle, e.name) for e in a.runner.events] == \
        [(e.cycle, e.name) for e in b.runner.events]
    assert native.metrics.keys() == python.metrics.keys()
    for name, value in native.metrics.items():
        if name in ("wall_time_s", "real_time_factor"):
            continue
        if isinstance(value, float):  # computed from plant traces: rounding only
            assert value == pytest.approx(python.metrics[name], rel=1e-9, abs=1e-12), name
        else:
            assert value == python.metrics[name], name
    for name in ("irq.IRQ7", "pin.GPIOA.0", "plant.amplifier_mode"):
        assert np.array_equal(a.trace.get(name).values(), b.trace.get(name).values())
    for name, scale in (("plant.position_tracks", 2e4), ("plant.velocity_m_s", 1.3),
                        ("plant.current_A", 1.0)):
        assert np.array_equal(a.trace.get(name).ticks(), b.trace.get(name).ticks())
        assert np.max(np.abs(a.trace.get(name).values() - b.trace.get(name).values())) \
            <= 1e-12 * scale
