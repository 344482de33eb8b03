"""The 20,000-track seek with each of the disk's fast paths on and off gives the same run,
bit for bit: the servo demodulator's registers served in C (``COSIM_NATIVE_SERVO``), the
DAC's DR writes timed in C (``COSIM_NATIVE_TIMING``) and applied by the DAC in one call
(``COSIM_DIRECT_DAC``), the native ZOH step's outputs returned as a list
(``COSIM_NATIVE_OUTPUT_LIST``), and the ZOH discretisations shared
across runs by content (``COSIM_SHARED_ZOH``).

(The native ZOH step itself is compared with numpy's, to rounding, in
test_disk_native.py.)"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cosim.analog.solvers import zoh_discretisation, zoh_native
from cosim.iss.mmio_access import MmioAccesses
from cosim.iss.peripherals.servo_demod import native_library
from cosim.sync.timed_writes import timing_library
from cosim.testbench import load_testbench, run_variant
from cosim.testbench.record import RunRecord
from tests.testbenches.test_disk_turn import assert_same_seek

ROOT = Path(__file__).resolve().parents[2]
LONG_SEEK = ROOT / "testbenches" / "disk_seek_long.toml"
def _seek() -> RunRecord:
    return run_variant(load_testbench(LONG_SEEK, []))


@pytest.mark.skipif(native_library() is None, reason="_servoregs is not built")
def test_servo_registers_in_c_give_the_same_seek(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    native = _seek()
    registers = native.simulation.devices["SERVO0"].registers  # type: ignore[attr-defined]
    # Four accesses a mark (SR read and clear, TRACK, PES) never reached Python.
    assert registers.native_accesses >= 4 * native.simulation.devices["SERVO0"].count - 8
    monkeypatch.setenv("COSIM_NATIVE_SERVO", "0")
    python = _seek()
    assert python.simulation.devices["SERVO0"].registers.native_accesses == 0  # type: ignore[attr-defined]
    assert_same_seek(native, python)


def test_shared_discretisations_give_the_same_seek(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    zoh_discretisation._shared.clear()
    first = _seek()    # builds the shared discretisations
    second = _seek()   # takes them, with their matrices, as built by the first run
    monkeypatch.setenv("COSIM_SHARED_ZOH", "0")
    private = _seek()
    assert first.simulation.runner is not None
    assert first.simulation.runner.solver.shared
    assert private.simulation.runner is not None
    assert not private.simulation.runner.solver.shared
    assert_same_seek(first, second)
    assert_same_seek(first, private)


@pytest.mark.skipif(timing_library() is None, reason="_timedwrite is not built")
def test_dac_writes_timed_in_c_give_the_same_seek(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    native = _seek()
    timed = native.simulation.timed_writes
    assert timed is not None
    in_c, _in_python = timed.counts()
    # Every DR write of the servo loop but the very first ones was timed in C.
    assert in_c >= len(native.simulation.devices["DAC0"].writes) - 2 > 300
    monkeypatch.setenv("COSIM_NATIVE_TIMING", "0")
    python = _seek()
    assert python.simulation.timed_writes is None
    assert_same_seek(native, python)


@pytest.mark.skipif(timing_library() is None, reason="_timedwrite is not built")
def test_dac_stores_applied_directly_give_the_same_seek(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    # The DAC write applied in Python (the native turn, test_disk_turn.py, applies it in C).
    monkeypatch.setenv("COSIM_NATIVE_TURN", "plant")
    applied: list[int] = []
    through_layers = MmioAccesses.apply_timed_write

    def counted(self: MmioAccesses, address: int, size: int, value: int, cycle: int) -> None:
        applied.append(cycle)
        through_layers(self, address, size, value, cycle)

    monkeypatch.setattr(MmioAccesses, "apply_timed_write", counted)
    direct = _seek()
    # Only the first store, before its address was routed, took the layers.
    assert len(applied) <= 2
    assert len(direct.simulation.devices["DAC0"].writes) > 300
    monkeypatch.setenv("COSIM_DIRECT_DAC", "0")
    applied.clear()
    layered = _seek()
    assert len(applied) >= len(layered.simulation.devices["DAC0"].writes) - 2
    assert_same_seek(direct, layered)


@pytest.mark.skipif(zoh_native.native_advance_list() is None,
                    reason="_zohscan is not built or is switched off")
def test_native_step_outputs_as_a_list_give_the_same_seek(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    # The plant advanced by the solver (the native runner, test_disk_turn.py, steps it).
    monkeypatch.setenv("COSIM_NATIVE_TURN", "0")
    listed = _seek()
    assert listed.simulation.runner is not None
    quick = listed.simulation.runner.solver._quick  # type: ignore[attr-defined]
    assert quick is not None and quick[8] is not None  # the last quiet step took the list
    monkeypatch.setenv("COSIM_NATIVE_OUTPUT_LIST", "0")
    arrays = _seek()
    assert arrays.simulation.runner is not None
    assert arrays.simulation.runner.solver._quick[8] is None  # type: ignore[attr-defined]
    assert_same_seek(listed, arrays)


def test_native_step_list_and_array_outputs_are_the_same_floats() -> None:
    module = zoh_native._module()
    if module is None or not hasattr(module, "advance_list"):
        pytest.skip("_zohscan is not built")
    rng = np.random.default_rng(5)
    n, m, p, samples = 3, 1, 2, 4
    for _ in range(50):
        stacked = rng.normal(scale=0.1, size=(samples * n, n + m))
        cd = rng.normal(size=(p, n + m))
        x0, u = rng.normal(size=n), rng.normal(size=m)
        # One event, x0 - 10 rising: never crosses for these states.
        table = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, -10.0])
        out_a, out_b, y = np.empty(n), np.empty(n), np.empty(p)
        assert module.advance(stacked, samples, x0, u, table, out_a, cd, y) == 0
        outputs = module.advance_list(stacked, samples, x0, u, table, out_b, cd)
        assert outputs == y.tolist() and np.array_equal(out_a, out_b)
    crossing = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, -float(x0[0])])
    y = np.empty(p)
    status = module.advance(stacked, samples, x0, u, crossing, np.empty(n), cd, y)
    assert module.advance_list(stacked, samples, x0, u, crossing, np.empty(n), cd) == status


def test_every_native_path_off_gives_the_same_seek(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """With all of them off at once (the plant's native ZOH step stays on: it is compared
    with numpy's in test_disk_native.py, to rounding)."""
    firmware("hdd-m4f", "demos/disk_servo")
    native = _seek()
    for variable in ("COSIM_NATIVE_SERVO", "COSIM_NATIVE_TIMING", "COSIM_SHARED_ZOH",
                     "COSIM_DIRECT_DAC", "COSIM_NATIVE_OUTPUT_LIST", "COSIM_NATIVE_TURN"):
        monkeypatch.setenv(variable, "0")
    assert_same_seek(native, _seek())


@pytest.mark.skipif(timing_library() is None, reason="_timedwrite is not built")
def test_a_pending_replay_is_told_to_the_timed_write_regions(
        firmware: Callable[[str, str], Path]) -> None:
    from cosim.testbench.assembly import build_simulation
    from cosim.testbench.runner import trace_names

    firmware("hdd-m4f", "demos/disk_servo")
    bench = load_testbench(LONG_SEEK, [])
    sim, _captures = build_simulation(bench, trace_names(bench))
    assert sim.timed_writes is not None
    regions = list(sim.timed_writes._regions.values())
    assert regions and all(region.replay_pending == 0 for region in regions)
    mmio = sim.cpu.mmio
    mmio.pending = (True, sim.devices["DAC0"].base + 4)
    mmio.begin_replay()  # what a stop for a replay does: C must leave the access alone
    assert all(region.replay_pending == 1 for region in regions)
    mmio.cancel_replay()
    assert all(region.replay_pending == 0 for region in regions)
