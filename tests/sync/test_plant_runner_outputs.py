"""PlantRunner outputs: computed once per committed instant, never stale, and a disk seek
through the runner is the same twice."""

from __future__ import annotations

import numpy as np

from cosim.analog.models.disk_actuator import SATURATED_HIGH, DiskActuator
from cosim.analog.models.rlc_lowpass import RlcLowPass
from cosim.analog.solvers import ZohSolver
from cosim.iss.scheduler import CycleScheduler
from cosim.sync.plant_runner import PlantRunner

CLOCK_HZ = 80_000_000
MARK_CYCLES = 3333


class _CountingRlc(RlcLowPass):
    def __init__(self) -> None:
        super().__init__()
        self.output_calls = 0

    def output(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self.output_calls += 1
        return super().output(t_s, x, u)


def _runner(plant: object) -> PlantRunner:
    return PlantRunner(plant, ZohSolver(), CLOCK_HZ, CycleScheduler(), lookahead_cycles=1)


def test_outputs_are_computed_once_per_instant_and_follow_every_change() -> None:
    plant = _CountingRlc()
    runner = _runner(plant)
    runner.set_input(0, 1.0, 0)
    runner.advance_to(8_000)
    first = runner.output(0)
    assert runner.output_values() == [first] and runner.outputs().tolist() == [first]
    assert plant.output_calls == 1
    runner.advance_to(8_000)  # not a new instant
    assert runner.output(0) == first and plant.output_calls == 1
    runner.advance_to(16_000)
    later = runner.output(0)
    assert later > first and plant.output_calls == 2
    expected = float(plant.output(runner.time_s, runner.state, runner.inputs)[0])
    assert later == expected
    # A new array each time: a caller changing it changes nothing here.
    runner.outputs()[0] = -1.0
    assert runner.output(0) == later


def test_an_input_that_switches_the_mode_switches_the_outputs() -> None:
    plant = DiskActuator()
    runner = _runner(plant)
    mode_index = plant.index_of_output("amplifier_mode")
    runner.set_input(0, 3.3, 0)
    assert runner.output(mode_index) == 0.0
    # Full current from rest saturates the bridge as the back-EMF grows; the output seen
    # right after the located switch is the saturated mode's.
    at = 0
    while plant.mode != SATURATED_HIGH:
        at += MARK_CYCLES
        runner.advance_to(at)
    assert runner.output(mode_index) == 1.0
    assert runner.output_values() == plant.output(runner.time_s, runner.state,
                                                  runner.inputs).tolist()


def _seek_trace() -> tuple[list[list[float]], list[tuple[int, float, str]]]:
    runner = _runner(DiskActuator())
    recorded: list[list[float]] = []
    runner.on_commit.append(lambda _cycle: recorded.append(list(runner.output_values())))
    for k in range(1, 400):
        command_V = 3.3 if k < 150 else (0.0 if k < 260 else 1.65)
        runner.advance_to(k * MARK_CYCLES)
        runner.set_input(0, command_V, k * MARK_CYCLES + 222)
    return recorded, [(e.cycle, e.time_s, e.name) for e in runner.events]


def test_a_seek_through_the_runner_is_bit_identical_twice() -> None:
    first, first_events = _seek_trace()
    second, second_events = _seek_trace()
    assert {name for _, _, name in first_events} >= {"saturate", "desaturate_high"}
    assert first_events == second_events
    assert np.array(first).tobytes() == np.array(second).tobytes()


def test_traced_outputs_in_any_order_and_any_subset_are_the_outputs() -> None:
    from cosim.iss.board import load_board
    from cosim.iss.cpu import Cpu
    from cosim.sync.recording import Recorder
    from cosim.sync.trace import Trace

    plant = DiskActuator()
    cpu = Cpu(load_board("hdd-m4f"))
    runner = PlantRunner(plant, ZohSolver(), CLOCK_HZ, cpu.scheduler, lookahead_cycles=1)
    trace = Trace(CLOCK_HZ)
    recorder = Recorder(trace, cpu, {}, runner, plant)
    recorder.add("plant.current_A")  # one output first, then others out of order
    runner.set_input(0, 3.3, 100)
    recorder.add("plant.position_tracks")
    recorder.add("plant.amplifier_mode")
    expected: list[list[float]] = []
    for k in range(1, 60):
        runner.advance_to(k * MARK_CYCLES)
        expected.append(runner.output_values())
    for name, samples in (("current_A", 60), ("position_tracks", 59), ("amplifier_mode", 59)):
        channel = trace.get(f"plant.{name}")
        index = plant.index_of_output(name)
        assert len(channel) == samples
        assert channel.values().tolist()[-59:] == [row[index] for row in expected]
