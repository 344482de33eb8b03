"""The servo mark's turn in C (``COSIM_NATIVE_TURN``, cosim/sync/native_turn.py and
native_zoh.py) gives the disk seeks of the Python path bit for bit: cycles, instructions,
located events, syncs, the plant's state, every trace array, the servo's samples, the DAC's
writes and every metric. Each seek runs three ways: the whole turn in C, the native plant
runner alone (``plant``), and neither (``0``: PlantRunner and the solver, the reference).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosim.switches import switch_on
from cosim.sync.native_zoh import NativeZohRunner, turn_library
from cosim.sync.plant_runner import PlantRunner
from cosim.testbench import load_testbench, run_variant
from cosim.testbench.record import RunRecord

ROOT = Path(__file__).resolve().parents[2]
LONG_SEEK = ROOT / "testbenches" / "disk_seek_long.toml"
SHORT_SEEK = ROOT / "testbenches" / "disk_seek_short.toml"
UNTIMED = ("wall_time_s", "real_time_factor")

pytestmark = pytest.mark.skipif(
    turn_library() is None or not switch_on("COSIM_FASTIO"),
    reason="_zohturn is not built, or COSIM_FASTIO=0 turns the native paths off")


def _seek(bench: Path, overrides: list[tuple[str, Any]]) -> RunRecord:
    return run_variant(load_testbench(bench, overrides))


def assert_same_seek(a: RunRecord, b: RunRecord) -> None:
    """Two disk runs are the same, bit for bit, in everything a run records."""
    sa, sb = a.simulation, b.simulation
    assert (sa.cycles, sa.cpu.instructions) == (sb.cycles, sb.cpu.instructions)
    assert sa.runner is not None and sb.runner is not None
    assert sa.runner.events == sb.runner.events
    assert sa.runner.syncs == sb.runner.syncs
    assert sa.runner.cycles == sb.runner.cycles
    assert np.array_equal(sa.runner.state, sb.runner.state)
    assert np.array_equal(sa.runner.inputs, sb.runner.inputs)
    assert sa.runner.output_values() == sb.runner.output_values()
    assert {k: v for k, v in a.metrics.items() if k not in UNTIMED} == \
        {k: v for k, v in b.metrics.items() if k not in UNTIMED}
    assert sa.trace.names() == sb.trace.names()
    for name in sa.trace.names():
        assert np.array_equal(sa.trace.get(name).ticks(), sb.trace.get(name).ticks()), name
        assert np.array_equal(sa.trace.get(name).values(), sb.trace.get(name).values()), name
    servo_a, servo_b = sa.devices["SERVO0"], sb.devices["SERVO0"]
    assert servo_a.samples == servo_b.samples
    assert (servo_a.count, servo_a.track, servo_a.pes) == \
        (servo_b.count, servo_b.track, servo_b.pes)
    assert servo_a.registers.words[:] == servo_b.registers.words[:]
    dac_a, dac_b = sa.devices["DAC0"], sb.devices["DAC0"]
    assert dac_a.writes == dac_b.writes
    assert dac_a.dropped == dac_b.dropped
    assert dac_a.bank.values == dac_b.bank.values
    assert sa.cpu.clock.sleep_cycles == sb.cpu.clock.sleep_cycles


def _three_ways(monkeypatch: pytest.MonkeyPatch, bench: Path,
                overrides: list[tuple[str, Any]]) -> tuple[RunRecord, ...]:
    runs = []
    for mode in ("1", "plant", "0"):
        monkeypatch.setenv("COSIM_NATIVE_TURN", mode)
        runs.append(_seek(bench, overrides))
    return tuple(runs)


def test_long_seek_is_the_same_with_the_turn_in_c(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    turn, plant, python = _three_ways(monkeypatch, LONG_SEEK, [])
    runner = turn.simulation.runner
    assert isinstance(runner, NativeZohRunner) and runner.is_native
    assert type(python.simulation.runner) is PlantRunner
    # Most marks and DAC writes never reached Python, nor did most syncs.
    marks = turn.simulation.devices["SERVO0"].native_turn.record.native_marks
    assert marks > 0.8 * turn.simulation.devices["SERVO0"].count
    dac = turn.simulation.devices["DAC0"].native
    assert dac.native_writes > 0.9 * len(turn.simulation.devices["DAC0"].writes)
    assert runner.native.native_syncs > 0.9 * runner.syncs
    assert turn.simulation.cpu.wake is not None
    assert turn.simulation.cpu.wake.wakes() >= marks - 2
    # The runner alone: the marks and the DAC writes in Python.
    assert plant.simulation.devices["SERVO0"].native_turn is None
    assert plant.simulation.devices["DAC0"].native is None
    assert plant.simulation.runner.native.native_syncs > 0.9 * plant.simulation.runner.syncs
    # The saturation's crossings were located (by Python, from C's state).
    assert len(python.simulation.runner.events) > 0
    assert_same_seek(turn, python)
    assert_same_seek(plant, python)


@pytest.mark.parametrize("overrides", [
    [],
    [("globals.auto_seek_tracks", 100)],
    [("globals.auto_seek_tracks", -10), ("plant.parameters.on_resistance_ohm", "3 ohm")],
    [("plant.parameters.resonance_hz", "3 kHz")],
    [("peripherals.DAC0.drop_every", 4)],       # a DAC with faults: its writes in Python
    [("peripherals.DAC0.update_delay_s", "15 us")],
    [("peripherals.SERVO0.marks_per_rev", 120)],
], ids=["one_track", "100_tracks", "back_10_high_r_on", "resonance", "lost_dac", "late_dac",
        "120_marks"])
def test_short_seeks_are_the_same_with_the_turn_in_c(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path],
        overrides: list[tuple[str, Any]]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    turn, plant, python = _three_ways(monkeypatch, SHORT_SEEK, overrides)
    assert turn.simulation.devices["SERVO0"].native_turn.record.native_marks > 0
    assert_same_seek(turn, python)
    assert_same_seek(plant, python)


def test_a_run_in_pieces_and_a_trace_read_midway_are_the_same(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """Stopping the run between marks and reading the trace folds C's logs in, and the run
    goes on from there as the Python path does."""
    from cosim.testbench.assembly import build_simulation
    from cosim.testbench.runner import trace_names

    firmware("hdd-m4f", "demos/disk_servo")
    bench = load_testbench(SHORT_SEEK, [])
    results = []
    for mode in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE_TURN", mode)
        sim, _captures = build_simulation(bench, trace_names(bench))
        lengths = []
        for until in (30_001, 55_555, 100_000, 163_334, 240_000):
            sim.run(until_cycles=until, sync_plant=until % 2 == 0)
            lengths.append(len(sim.trace.get("plant.position_tracks").ticks()))
        results.append((lengths, sim.trace.get("plant.position_tracks").values().tobytes(),
                        sim.devices["SERVO0"].samples, sim.devices["DAC0"].writes,
                        sim.cycles, sim.runner.state.tolist()))
    assert results[0][0]  # the sink heard of the saturation
    assert results[0] == results[1]


def test_the_irq_trace_told_the_exception_log_at_once_is_the_same(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """``COSIM_IRQ_LOG``: FastReturn.flush hands the irq.* recorder the native exception
    log as one list instead of one observer call per entry and return."""
    firmware("hdd-m4f", "demos/disk_servo")
    for bench in (LONG_SEEK, SHORT_SEEK):
        monkeypatch.setenv("COSIM_IRQ_LOG", "1")
        at_once = _seek(bench, [])
        observer = at_once.simulation.cpu.scs.state.observer
        assert getattr(observer, "observe_log", None) is not None
        monkeypatch.setenv("COSIM_IRQ_LOG", "0")
        one_by_one = _seek(bench, [])
        assert one_by_one.simulation.cpu.scs.state.observer.observe_log is None
        assert len(at_once.simulation.trace.get("irq.IRQ7").ticks()) > 200
        assert_same_seek(at_once, one_by_one)


def test_a_runner_given_an_event_sink_goes_on_in_python_from_where_c_left_it(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """An event wired to a sink midway (as a physics watchpoint or an IRQ wiring would)
    hands the plant to PlantRunner's code for good; the marks then stay in Python. Also
    when the hand-over comes at a DAC write's cycle, the plant's last commit: the next
    store at that cycle reaches the plant Python now holds, not the record C left."""
    from cosim.testbench.assembly import build_simulation
    from cosim.testbench.runner import trace_names

    firmware("hdd-m4f", "demos/disk_servo")
    bench = load_testbench(LONG_SEEK, [])
    monkeypatch.setenv("COSIM_NATIVE_TURN", "0")
    sim, _captures = build_simulation(bench, trace_names(bench))
    sim.run(until_cycles=400_000)
    write_cycle = next(int(cycle) for cycle, _volts in sim.devices["DAC0"].writes
                       if cycle > 120_000)
    for stop in (100_001, write_cycle):
        _check_hand_over_at(monkeypatch, bench, stop)


def _check_hand_over_at(monkeypatch: pytest.MonkeyPatch, bench: Any, stop: int) -> None:
    from cosim.testbench.assembly import build_simulation
    from cosim.testbench.runner import trace_names

    results = []
    for mode in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE_TURN", mode)
        sim, _captures = build_simulation(bench, trace_names(bench))
        sim.run(until_cycles=stop)
        crossings: list[tuple[int, bool]] = []
        heard = crossings.append
        sim.runner.connect_event("saturate", lambda cycle, level, heard=heard: heard(
            (cycle, level)))
        if mode == "1":
            assert isinstance(sim.runner, NativeZohRunner) and not sim.runner.is_native
            assert not sim.devices["SERVO0"].wake_capable()
        sim.run(until_cycles=1_600_000)
        results.append((crossings, sim.runner.events, sim.cycles, sim.runner.state.tolist(),
                        sim.trace.get("plant.velocity_m_s").values().tobytes(),
                        sim.devices["SERVO0"].samples, sim.devices["DAC0"].writes))
    assert results[0][0]  # the sink heard of the saturation
    assert results[0] == results[1]


def test_a_commit_listener_added_midway_hears_every_later_sync(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """The commits C logged for the trace are recorded before the listeners change, and
    with a listener of its own the plant then syncs in Python, each heard."""
    from cosim.testbench.assembly import build_simulation
    from cosim.testbench.runner import trace_names

    firmware("hdd-m4f", "demos/disk_servo")
    bench = load_testbench(SHORT_SEEK, [])
    results = []
    for mode in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE_TURN", mode)
        sim, _captures = build_simulation(bench, trace_names(bench))
        sim.run(until_cycles=100_001, sync_plant=False)
        runner = sim.runner
        heard: list[tuple[int, list[float]]] = []

        def listener(cycle: int, runner: Any = runner, heard: Any = heard) -> None:
            heard.append((cycle, list(runner.output_values())))

        runner.on_commit.append(listener)
        sim.run(until_cycles=200_000)
        runner.on_commit.remove(listener)
        sim.run(until_cycles=300_000)
        results.append((heard, sim.trace.get("plant.current_A").ticks().tobytes(),
                        sim.trace.get("plant.current_A").values().tobytes(),
                        sim.devices["SERVO0"].samples, sim.cycles))
    assert len(results[0][0]) > 50
    assert results[0] == results[1]


def test_interval_lengths_past_a_full_step_table_sync_in_python_alike(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """A mode's table of steps holds 256 interval lengths; the syncs over any other length
    take Python's path, with the same results. (Private discretisations: the table of a
    shared one would stay full for the tests after.)"""
    import ctypes

    from cosim.sync import native_zoh
    from cosim.testbench.assembly import build_simulation
    from cosim.testbench.runner import trace_names

    firmware("hdd-m4f", "demos/disk_servo")
    monkeypatch.setenv("COSIM_SHARED_ZOH", "0")
    bench = load_testbench(SHORT_SEEK, [])
    results = []
    for mode in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE_TURN", mode)
        sim, _captures = build_simulation(bench, trace_names(bench))
        runner = sim.runner
        if mode == "1":
            assert isinstance(runner, NativeZohRunner)
            library = native_zoh.turn_library()
            assert library is not None
            dummy = np.zeros(1)
            solver = runner.solver
            disc = solver.discretisation(runner.plant)   # the linear mode's
            steps, arrays = native_zoh._steps_of(disc, solver.max_event_samples)
            arrays.append(dummy)
            for k in range(native_zoh.STEP_SLOTS // 2):   # lengths no sync has
                assert library.zt_set_step(ctypes.addressof(steps), 1e-300 * (k + 1), 1,
                                           dummy.ctypes.data) == 0
            assert library.zt_set_step(ctypes.addressof(steps), 1.0, 1,
                                       dummy.ctypes.data) == -1
        sim.run(until_cycles=400_000)
        if mode == "1":
            assert runner.native.native_syncs == 0  # the linear mode's every sync
            assert runner.syncs > 100
        results.append((sim.trace.get("plant.position_tracks").values().tobytes(),
                        sim.trace.get("plant.position_tracks").ticks().tobytes(),
                        sim.devices["SERVO0"].samples, sim.devices["DAC0"].writes,
                        runner.state.tolist(), runner.syncs, sim.cycles))
    assert results[0] == results[1]


# Every third servo mark falls on a 1000-cycle trace tick: a tick the wake fires right
# after a mark that pended the servo's interrupt holds the ticks up to the next event,
# which must see what the handler wrote (fw.marks_seen).
TICK_ON_MARKS = [("trace.signals", ["pin.GPIOA.0", "plant.position_tracks", "irq.IRQ7",
                                     "plant.velocity_m_s", "plant.current_A",
                                     "plant.command_A", "fw.marks_seen", "fw.seeks_done"]),
                 ("trace.period", "12.5 us"), ("testbench.duration", "6 ms")]


def _turn_and_samples(monkeypatch: pytest.MonkeyPatch, mode: str) -> None:
    for name in ("COSIM_NATIVE_TURN", "COSIM_WAKE_SAMPLES", "COSIM_NATIVE_WAKE"):
        monkeypatch.setenv(name, mode)


def test_ticks_held_after_a_mark_at_the_same_cycle_see_its_handler(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    firmware("hdd-m4f", "demos/disk_servo")
    runs = []
    for mode in ("1", "0"):
        _turn_and_samples(monkeypatch, mode)
        runs.append(_seek(SHORT_SEEK, TICK_ON_MARKS))
    native, python = runs
    wake = native.simulation.cpu.wake
    assert wake is not None
    assert {"SERVO0 marks", "trace samples"} <= {source.name for source in wake.sources}
    assert_same_seek(native, python)
    assert native.simulation.cpu.scheduler.sequence_counter.value == \
        python.simulation.cpu.scheduler.sequence_counter.value
    # And as one event per tick records them (the reference for skipping ticks).
    from cosim.sync.sampling import PeriodicSampler
    monkeypatch.setattr(PeriodicSampler, "skip_while_asleep", False)
    every_tick = _seek(SHORT_SEEK, TICK_ON_MARKS).simulation.trace.get("fw.marks_seen")
    marks_seen = native.simulation.trace.get("fw.marks_seen")
    assert np.array_equal(marks_seen.ticks(), every_tick.ticks())
    assert np.array_equal(marks_seen.values(), every_tick.values())


def test_a_sample_that_raises_in_the_wake_loses_nothing_else(
        monkeypatch: pytest.MonkeyPatch, firmware: Callable[[str, str], Path]) -> None:
    """The error surfaces, and the CPU is left as in Python: the mark's interrupt of the
    same cycle pended, the sample's event gone, every other event back in the queue."""
    from cosim.sync import recording
    from cosim.testbench.assembly import build_simulation
    from cosim.testbench.runner import trace_names

    class Boom(Exception):
        pass

    real_sample = recording.Recorder.sample

    def sample(self: Any, cycle: int) -> None:
        if cycle == 10_000:
            raise Boom(cycle)
        real_sample(self, cycle)

    monkeypatch.setattr(recording.Recorder, "sample", sample)
    firmware("hdd-m4f", "demos/disk_servo")
    bench = load_testbench(SHORT_SEEK, TICK_ON_MARKS)
    left = []
    for mode in ("1", "0"):
        _turn_and_samples(monkeypatch, mode)
        sim, _captures = build_simulation(bench, trace_names(bench))
        with pytest.raises(Boom):
            sim.run(until_cycles=100_000)
        cpu = sim.cpu
        live = sorted((entry[3].cycle, entry[3].sequence, entry[3].name)
                      for entry in cpu.scheduler._heap if not entry[3].cancelled)
        left.append((sorted(cpu.scs.state.pending), cpu.cycles, cpu.sleeping,
                     cpu.clock.sleep_cycles, live))
    assert left[0][0], "the mark's interrupt of that cycle is pending"
    assert left[0] == left[1]
