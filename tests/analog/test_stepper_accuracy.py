"""The stepper motor under the adaptive solver with the model's recommended tolerances,
against a tight, independent solve_ivp of the same equations and events.

The drive is the sketch's: Arduino 4-wire full steps, each step two pin writes a few
microseconds apart, at 100 steps/s (the rotor rings, reverses and sticks between steps)
and at 400 steps/s (it keeps turning), with the state observed every 0.5 ms as a trace
would.  The solver sees what it sees in a co-simulation: held inputs, a restart at every
pin write, calls that continue one another, located halt and release events.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.analog.models.stepper_motor import (
    HALT,
    RECOMMENDED_TOLERANCES,
    RELEASE,
    StepperMotor,
)
from cosim.analog.solvers import AdaptiveSolver, LocatedEvent, Solver
from tests.analog.stepper_drive import drive

ROWS = [(1, 0, 1, 0), (0, 1, 1, 0), (0, 1, 0, 1), (1, 0, 0, 1)]   # Arduino 4-wire
PIN_GAP_S = 4e-6            # between two digitalWrite calls of one step
OBSERVE_S = 0.5e-3

# Bounds on |adaptive - reference| over the whole drive (measured with LSODA: 3e-7 rad,
# 2.4e-4 rad/s, 1.8e-6 A, 1e-7 s; with DOPRI5: 1.4e-7 rad, 1.1e-4 rad/s, 1.1e-6 A).  A
# full step is 0.0314 rad and the held phase current 0.33 A: the bounds are 1e-4 of a
# step and 3e-5 of the current.
ANGLE_BOUND_RAD = 3e-6
SPEED_BOUND_RAD_S = 2e-3
CURRENT_BOUND_A = 1e-5
EVENT_TIME_BOUND_S = 1e-6


class SolveIvpReference:
    """solve_ivp (DOP853, rtol 1e-11) per held interval, the mode's event terminal.

    Only the event of the current mode is given (halt while turning, release while
    stuck): the other one is a constant there, and solve_ivp counts a function sitting at
    zero (halt while stuck) as a crossing at every start.
    """

    def advance(self, plant: StepperMotor, t0_s: float, x0: np.ndarray, u: np.ndarray,
                t1_s: float, *, stop_at_event: bool = True
                ) -> tuple[float, np.ndarray, list[LocatedEvent]]:
        """To t1_s or the first event, with on_event applied (as the Solver protocol)."""
        functions = []
        live = HALT if plant.direction != 0 else RELEASE
        for spec in (spec for spec in plant.events() if spec.name == live):
            def g(t_s: float, x: np.ndarray, name: str = spec.name) -> float:
                return plant.event_value(name, t_s, x, u)

            g.terminal, g.direction = True, spec.direction  # type: ignore[attr-defined]
            functions.append(g)
        sol = solve_ivp(lambda t, x: plant.derivatives(t, x, u), (t0_s, t1_s), x0,
                        method="DOP853", rtol=1e-11, atol=1e-13, events=functions)
        if sol.status == 1:
            t_event_s, index = min((float(times[0]), i)
                                   for i, times in enumerate(sol.t_events) if len(times))
            name = live
            x = plant.on_event(name, t_event_s, sol.y_events[index][0], u)
            return t_event_s, x, [LocatedEvent(name, t_event_s, x.copy())]
        return t1_s, sol.y[:, -1].copy(), []


def _drive() -> tuple[list[tuple[float, int, float]], float]:
    """(time, pin index, level) of every pin write, and the end time (s)."""
    writes: list[tuple[float, int, float]] = []
    t_s, row = 0.0, 0
    for rate_sps, steps, direction in ((100, 6, 1), (100, 6, -1), (400, 12, 1)):
        for _ in range(steps):
            t_s += 1.0 / rate_sps
            new_row = (row + direction) % 4
            changed = [i for i in range(4) if ROWS[new_row][i] != ROWS[row][i]]
            for k, pin in enumerate(changed):
                writes.append((t_s + k * PIN_GAP_S, pin, float(ROWS[new_row][pin])))
            row = new_row
    return writes, t_s + 0.02


def _simulate(solver: Solver) -> tuple[np.ndarray, list[LocatedEvent], StepperMotor]:
    """Observed (t, state) rows and the located events, driven like a co-simulation."""
    plant = StepperMotor()
    writes, end_s = _drive()
    rows, events = drive(plant, solver, [(t_s, [(pin, level)]) for t_s, pin, level in writes],
                         end_s, OBSERVE_S)
    return rows, events, plant


# LSODA, and DOPRI5: the testbench's, whose restarts begin at the step size reached; it
# runs in C when the native library is built, and "DOPRI5-python" is its Python reference.
METHODS = ("LSODA", "DOPRI5", "DOPRI5-python")


def _solver(method: str) -> AdaptiveSolver:
    if method == "DOPRI5-python":
        return AdaptiveSolver("DOPRI5", native=False)
    return AdaptiveSolver(method)


@pytest.fixture(scope="module")
def reference() -> tuple[np.ndarray, list[LocatedEvent], StepperMotor]:
    return _simulate(SolveIvpReference())


@pytest.fixture(scope="module", params=METHODS)
def runs(request: pytest.FixtureRequest,
         reference: tuple[np.ndarray, list[LocatedEvent], StepperMotor]
         ) -> dict[str, tuple[np.ndarray, list[LocatedEvent], StepperMotor]]:
    return {"adaptive": _simulate(_solver(request.param)), "reference": reference}


def test_the_drive_exercises_sticking_reversing_and_running(runs: dict) -> None:
    _states, events, plant = runs["reference"]
    names = [event.name for event in events]
    assert names.count(HALT) >= 12 and RELEASE in names
    rows = runs["reference"][0]
    steps = (plant._n * rows[-1, 1] - math.pi / 4.0) / (math.pi / 2.0)
    assert steps == pytest.approx(12.0, abs=0.3)     # 6 - 6 + 12, none lost


def test_trajectory_within_bounds_of_the_reference(runs: dict) -> None:
    adaptive, reference = runs["adaptive"][0], runs["reference"][0]
    np.testing.assert_array_equal(adaptive[:, 0], reference[:, 0])
    error = np.abs(adaptive[:, 1:] - reference[:, 1:])
    assert error[:, 0].max() < ANGLE_BOUND_RAD
    assert error[:, 1].max() < SPEED_BOUND_RAD_S
    assert error[:, 2:].max() < CURRENT_BOUND_A


def test_same_events_at_the_same_times(runs: dict) -> None:
    adaptive, reference = runs["adaptive"][1], runs["reference"][1]
    assert [e.name for e in adaptive] == [e.name for e in reference]
    times = np.array([e.time_s for e in adaptive]) - np.array([e.time_s for e in reference])
    assert np.max(np.abs(times)) < EVENT_TIME_BOUND_S


@pytest.mark.parametrize("method", METHODS)
def test_recommended_tolerances_are_what_the_solver_uses(method: str) -> None:
    rtol, atol = _solver(method).tolerances(StepperMotor())
    assert (rtol, atol) == (RECOMMENDED_TOLERANCES["rtol"], RECOMMENDED_TOLERANCES["atol"])
