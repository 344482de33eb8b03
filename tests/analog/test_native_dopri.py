"""The native DOPRI5 (cosim/analog/native/_dopri.c) against its Python reference.

The C loop repeats the Python DOPRI5's arithmetic and event location expression by
expression, so on the same drive the two give the same states, events and step sizes,
bit for bit; the physics itself is checked against an independent solve_ivp in
test_stepper_accuracy.py, for both paths. The drive runs the stepper through sticking,
reversing, running and past its pull-out rate, with both one-write steps (all coil pins
in one BSRR write) and pin-by-pin steps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.analog import native
from cosim.analog.models.rc_lowpass import RcLowPass
from cosim.analog.models.stepper_motor import HALT, RELEASE, StepperMotor
from cosim.analog.solvers import AdaptiveSolver, LocatedEvent, SolverError
from cosim.analog.solvers.events import bracketed_crossing
from tests.analog.stepper_drive import drive

needs_native = pytest.mark.skipif(not native.available(),
                                  reason="native DOPRI5 not built (or COSIM_NATIVE_PLANT=0)")

ROWS = [(1, 0, 1, 0), (0, 1, 1, 0), (0, 1, 0, 1), (1, 0, 0, 1)]   # Arduino 4-wire
PIN_GAP_S = 3e-6


def _drive() -> tuple[list[tuple[float, list[tuple[int, float]]]], float]:
    """(time, [(pin, level), ...]) of every write, and the end time (s)."""
    writes: list[tuple[float, list[tuple[int, float]]]] = []
    t_s, row = 0.0, 0
    plan = ((100, 5, 1, True), (100, 5, -1, False), (500, 20, 1, True), (2000, 40, 1, True),
            (300, 10, -1, False))
    for rate_sps, steps, direction, one_write in plan:
        for _ in range(steps):
            t_s += 1.0 / rate_sps
            new_row = (row + direction) % 4
            changed = [(pin, float(ROWS[new_row][pin])) for pin in range(4)
                       if ROWS[new_row][pin] != ROWS[row][pin]]
            if one_write:
                writes.append((t_s, changed))
            else:
                writes += [(t_s + k * PIN_GAP_S, [change]) for k, change in enumerate(changed)]
            row = new_row
    return writes, t_s + 0.03


def _simulate(solver: AdaptiveSolver) -> tuple[np.ndarray, list[LocatedEvent]]:
    """(t, state) at every write and every 0.7 ms, and the located events."""
    writes, end_s = _drive()
    return drive(StepperMotor(), solver, writes, end_s, observe_s=0.7e-3)


@pytest.fixture(scope="module")
def python_run() -> tuple[np.ndarray, list[LocatedEvent]]:
    return _simulate(AdaptiveSolver("DOPRI5", native=False))


@needs_native
def test_native_gives_the_python_states_and_events_bit_for_bit(python_run: tuple) -> None:
    rows, events = _simulate(AdaptiveSolver("DOPRI5", native=True))
    reference_rows, reference_events = python_run
    names = [event.name for event in reference_events]
    assert names.count(HALT) > 10 and RELEASE in names      # the drive sticks and slips
    final_steps = (50.0 * reference_rows[-1, 1] - math.pi / 4.0) / (math.pi / 2.0)
    assert abs(final_steps - 40.0) > 2.0                     # and loses steps at 2000/s
    np.testing.assert_array_equal(rows, reference_rows)
    assert [(e.name, e.time_s) for e in events] == [(e.name, e.time_s) for e in reference_events]
    for ours, theirs in zip(events, reference_events, strict=True):
        np.testing.assert_array_equal(ours.state, theirs.state)


@needs_native
def test_native_runs_are_deterministic() -> None:
    first, second = (_simulate(AdaptiveSolver("DOPRI5", native=True)) for _ in range(2))
    np.testing.assert_array_equal(first[0], second[0])
    assert [(e.name, e.time_s) for e in first[1]] == [(e.name, e.time_s) for e in second[1]]


@needs_native
def test_native_continues_and_restarts_at_the_python_step_sizes() -> None:
    plant_c, plant_py = StepperMotor(), StepperMotor()
    solvers = {"c": AdaptiveSolver("DOPRI5", native=True),
               "py": AdaptiveSolver("DOPRI5", native=False)}
    u = np.array([1.0, 0.0, 1.0, 0.0])
    hints = {}
    for name, plant in (("c", plant_c), ("py", plant_py)):
        solver, x, t_s = solvers[name], plant.initial_state(), 0.0
        for end_s in (1e-3, 2.5e-3, 4e-3):        # calls that continue one another
            t_s, x, _ = solver.advance(plant, t_s, x, u, end_s)
        hint = solver._step_hint
        assert hint is not None
        hints[name] = (hint[1], hint[2], x.tolist())
    assert hints["c"] == hints["py"]


def test_native_false_takes_python_and_native_true_needs_a_kernel() -> None:
    solver = AdaptiveSolver("DOPRI5", native=False)
    solver.advance(StepperMotor(), 0.0, StepperMotor().initial_state(), np.ones(4), 1e-3)
    assert solver._native_solver is None
    plant = RcLowPass()
    with pytest.raises(SolverError, match="no native DOPRI5 for RcLowPass"):
        AdaptiveSolver("DOPRI5", native=True).advance(plant, 0.0, plant.initial_state(),
                                                      np.ones(1), 1e-3)


def test_native_is_a_dopri5_option() -> None:
    with pytest.raises(ValueError, match="native=True needs DOPRI5"):
        AdaptiveSolver("LSODA", native=True)


def test_cosim_native_plant_0_selects_python(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COSIM_NATIVE_PLANT", "0")
    assert not native.available()
    solver = AdaptiveSolver("DOPRI5")
    plant = StepperMotor()
    solver.advance(plant, 0.0, plant.initial_state(), np.ones(4), 1e-3)
    assert solver._native_solver is None


@pytest.mark.parametrize(("g", "root_s"), [
    (lambda s: s - 0.3, 0.3),                         # linear: one secant step
    (lambda s: math.tanh(50.0 * (s - 0.71)), 0.71),   # flat ends: bisections needed
    (lambda s: 0.2 - s * s, math.sqrt(0.2)),          # falling
    (lambda s: (s - 0.5) ** 3, 0.5),                  # a triple root
])
def test_bracketed_crossing_ends_on_the_far_side_within_tolerance(g, root_s: float) -> None:
    calls: list[float] = []

    def counted(s: float) -> float:
        calls.append(s)
        return float(g(s))

    tolerance_s = 1e-12
    found_s = bracketed_crossing(counted, float(g(0.0)), float(g(1.0)), 1.0, tolerance_s)
    assert root_s <= found_s <= root_s + tolerance_s + 1e-15
    rising = g(0.0) < 0.0
    assert (g(found_s) >= 0.0) if rising else (g(found_s) <= 0.0)
    assert all(0.0 < s < 1.0 for s in calls) and len(calls) < 150
