"""The adaptive solver goes on integrating across calls that continue one another, and
restarts where the trajectory may change: inputs, state, time, plant mode or an event."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.analog.models.pendulum import Pendulum
from cosim.analog.solvers import AdaptiveSolver
from cosim.analog.solvers.adaptive import DEFAULT_ATOL, DEFAULT_RTOL
from tests.analog.plants import CoupledPendulums

METHODS = ("RK45", "LSODA", "Radau", "BDF")
X0 = np.array([0.4, 0.0, -0.3, 0.5])
TORQUE = np.array([0.02])


def _sampled(solver: AdaptiveSolver, plant: CoupledPendulums, instants_s: np.ndarray,
             x0: np.ndarray = X0, u: np.ndarray = TORQUE) -> np.ndarray:
    """The state at the last instant, reached through a call to every instant (s)."""
    t_s, x = 0.0, x0
    for t1_s in instants_s:
        t_s, x, _ = solver.advance(plant, t_s, x, u, float(t1_s))
    return x


class CountingPendulums(CoupledPendulums):
    """CoupledPendulums that counts its derivative evaluations."""

    def __init__(self) -> None:
        super().__init__()
        self.evaluations = 0

    def derivatives(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        self.evaluations += 1
        return super().derivatives(t_s, x, u)


@pytest.mark.parametrize("method", METHODS)
def test_observing_keeps_the_integration_going(method: str) -> None:
    # 1 ms samples and a few debugger-like single cycles of 62.5 ns: the solver keeps its
    # step size (and order) across them, so it does less work than restarting at each one
    # (measured: 1.3x fewer derivative evaluations for RK45 up to 3.5x for BDF).
    instants = np.concatenate([np.arange(1, 500) * 1e-3, 0.499 + np.arange(1, 50) * 62.5e-9,
                               [0.5]])
    continuing, restarting = CountingPendulums(), CountingPendulums()
    observed = _sampled(AdaptiveSolver(method), continuing, instants)
    _sampled(AdaptiveSolver(method, continue_between_calls=False), restarting, instants)
    plant = CoupledPendulums()
    reference = solve_ivp(lambda t, y: plant.derivatives(t, y, TORQUE), (0.0, 0.5), X0,
                          method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    assert np.max(np.abs(observed - reference)) < 1e-6
    assert continuing.evaluations < 0.8 * restarting.evaluations


@pytest.mark.parametrize("method", METHODS)
def test_continuing_agrees_with_restarting_every_call(method: str) -> None:
    plant = CoupledPendulums()
    instants = np.arange(1, 201) * 2.5e-3
    continued = _sampled(AdaptiveSolver(method, rtol=1e-10, atol=1e-12), plant, instants)
    restarted = _sampled(AdaptiveSolver(method, rtol=1e-10, atol=1e-12,
                                        continue_between_calls=False), plant, instants)
    reference = solve_ivp(lambda t, y: plant.derivatives(t, y, TORQUE), (0.0, 0.5), X0,
                          method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
    assert np.max(np.abs(continued - reference)) < 1e-6
    assert np.max(np.abs(continued - restarted)) < 1e-6


def test_same_run_twice_is_bit_identical() -> None:
    plant = CoupledPendulums()
    instants = np.cumsum(np.random.default_rng(3).uniform(1e-6, 4e-3, 300))
    runs = [_sampled(AdaptiveSolver("LSODA"), plant, instants) for _ in range(2)]
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_new_input_or_state_restarts_from_scratch() -> None:
    plant = CoupledPendulums()
    solver = AdaptiveSolver("LSODA")
    _t, x_mid, _ = solver.advance(plant, 0.0, X0, TORQUE, 0.2)
    for u, x in ((np.array([-0.01]), x_mid), (TORQUE, x_mid + 1e-9)):
        # The live integration from 0 s must not be used: the result is that of a fresh
        # solver started at 0.2 s.
        solver.advance(plant, 0.0, X0, TORQUE, 0.2)
        _t, after, _ = solver.advance(plant, 0.2, x, u, 0.3)
        _t, fresh, _ = AdaptiveSolver("LSODA").advance(plant, 0.2, x, u, 0.3)
        np.testing.assert_array_equal(after, fresh)


def test_a_changed_plant_mode_restarts() -> None:
    class Moded(CoupledPendulums):
        mode_attributes = ("gain",)

        def __init__(self) -> None:
            super().__init__()
            self.gain = 1.0

        def derivatives(self, t_s: float, x: np.ndarray, u: np.ndarray) -> np.ndarray:
            return super().derivatives(t_s, x, u * self.gain)

    plant = Moded()
    solver = AdaptiveSolver("RK45")
    _t, x_mid, _ = solver.advance(plant, 0.0, X0, TORQUE, 0.2)
    plant.gain = 3.0
    _t, after, _ = solver.advance(plant, 0.2, x_mid, TORQUE, 0.3)
    _t, fresh, _ = AdaptiveSolver("RK45").advance(plant, 0.2, x_mid, TORQUE, 0.3)
    np.testing.assert_array_equal(after, fresh)


def test_events_between_calls_are_found_once_on_their_call() -> None:
    # The bob passes the bottom inside a step that reaches past the requested instants:
    # each crossing is reported by the call whose interval holds it, exactly once.
    plant = Pendulum()
    x0 = np.array([1.0, 0.0])
    solver = AdaptiveSolver("LSODA")
    t_s, x, found = 0.0, x0, []
    for t1_s in np.arange(1, 601) * 5e-3:
        while t_s < t1_s:
            t_s, x, located = solver.advance(plant, t_s, x, np.zeros(1), float(t1_s))
            found += [event.time_s for event in located]
    single = AdaptiveSolver("LSODA", continue_between_calls=False)
    t_s, x, expected = 0.0, x0, []
    while t_s < 3.0:
        t_s, x, located = single.advance(plant, t_s, x, np.zeros(1), 3.0)
        expected += [event.time_s for event in located]
    assert len(found) == len(expected) >= 4
    np.testing.assert_allclose(found, expected, rtol=0, atol=1e-6)


def test_interleaved_solvers_keep_their_own_integration() -> None:
    # Two live LSODA integrations stepped alternately (scipy's LSODA keeps its state per
    # instance) give what each gives alone.
    plants = [CoupledPendulums(), CoupledPendulums(coupling_rate_s2=9.0)]
    instants = np.arange(1, 101) * 3e-3
    alone = [_sampled(AdaptiveSolver("LSODA"), p, instants) for p in plants]
    solvers = [AdaptiveSolver("LSODA"), AdaptiveSolver("LSODA")]
    states = [X0, X0]
    t_s = 0.0
    for t1_s in instants:
        for k in (0, 1):
            states[k] = solvers[k].advance(plants[k], t_s, states[k], TORQUE, float(t1_s))[1]
        t_s = float(t1_s)
    for k in (0, 1):
        np.testing.assert_array_equal(states[k], alone[k])


def test_tolerances_come_from_the_solver_then_the_plant_then_the_defaults() -> None:
    plant = CoupledPendulums()
    assert AdaptiveSolver().tolerances(plant) == (DEFAULT_RTOL, DEFAULT_ATOL)
    plant.solver_tolerances = {"rtol": 1e-5, "atol": (1e-6, 1e-4, 1e-6, 1e-4)}
    assert AdaptiveSolver().tolerances(plant) == (1e-5, (1e-6, 1e-4, 1e-6, 1e-4))
    assert AdaptiveSolver(rtol=1e-9).tolerances(plant) == (1e-9, (1e-6, 1e-4, 1e-6, 1e-4))
    assert AdaptiveSolver(rtol=1e-9, atol=1e-3).tolerances(plant) == (1e-9, 1e-3)
